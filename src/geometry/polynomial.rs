//! Real eigenvalues of a small dense matrix without a full eigen decomposition: the characteristic
//! polynomial from the Hessenberg form, and its real roots by Sturm-sequence isolation with a
//! safeguarded Newton polish. The five-point solver needs only the real eigenvalues of its 10×10
//! action matrix, and the implicit-QR Schur iteration that finds all of them (complex included)
//! was its most expensive step.
//!
//! Polynomials are coefficient slices, lowest degree first: `p[0] + p[1]·x + … + p[d]·xᵈ`.

use nalgebra::SMatrix;

/// Coefficients of a polynomial of degree at most 10, lowest first (the five-point solver's
/// characteristic polynomial); fixed-size so that the root finder allocates nothing per solve.
pub type Poly10 = [f64; 11];

/// `det(λI − H)` of a 10×10 upper Hessenberg matrix (entries below the subdiagonal are ignored),
/// by expanding along the last column of each leading principal block: with `p_k` the polynomial
/// of the leading k×k block, `p_k = (λ − h_kk)·p_{k−1} − Σ_{i<k} h_ik·(h_{i+1,i}⋯h_{k,k−1})·p_{i−1}`.
fn hessenberg_characteristic_polynomial(h: &SMatrix<f64, 10, 10>) -> Poly10 {
    let mut p = [[0.0; 11]; 11];
    p[0][0] = 1.0;
    for k in 1..=10 {
        let diagonal = h[(k - 1, k - 1)];
        let (done, rest) = p.split_at_mut(k);
        let current = &mut rest[0];
        let previous = &done[k - 1];
        for d in 0..k {
            current[d + 1] += previous[d];
            current[d] -= diagonal * previous[d];
        }
        let mut product = 1.0;
        for i in (1..k).rev() {
            product *= h[(i, i - 1)];
            let factor = h[(i - 1, k - 1)] * product;
            if factor != 0.0 {
                for (c, &q) in current.iter_mut().zip(&done[i - 1]) {
                    *c -= factor * q;
                }
            }
        }
    }
    p[10]
}

/// The characteristic polynomial `det(λI − A)` of a 10×10 matrix (monic, degree 10), through the
/// Householder reduction of A to Hessenberg form (a similarity, so the polynomial is the same).
pub fn characteristic_polynomial_10(a: &SMatrix<f64, 10, 10>) -> Poly10 {
    hessenberg_characteristic_polynomial(&a.hessenberg().h())
}

/// `p(x)` by Horner's rule.
fn evaluate(p: &[f64], x: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * x + c)
}

/// The number of coefficients of `p` without leading ones negligible next to its largest.
fn trimmed_len(p: &[f64]) -> usize {
    let scale = p.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
    let mut len = p.len();
    while len > 0 && p[len - 1].abs() <= 1e-13 * scale {
        len -= 1;
    }
    len
}

/// `−(a mod b)` into `out` (`b` trimmed, degree ≥ 1); returns the remainder's length before
/// trimming (`deg b` coefficients).
fn negated_remainder(a: &[f64], b: &[f64], out: &mut Poly10) -> usize {
    let mut r = [0.0; 11];
    r[..a.len()].copy_from_slice(a);
    let db = b.len() - 1;
    let lead = b[db];
    for top in (db..a.len()).rev() {
        let q = r[top] / lead;
        for (k, &bk) in b.iter().enumerate() {
            r[top - db + k] -= q * bk;
        }
    }
    *out = [0.0; 11];
    for (o, &c) in out.iter_mut().zip(&r[..db]) {
        *o = -c;
    }
    db
}

/// A Sturm sequence p, p′, −rem(p, p′), … (at most 11 polynomials of degree ≤ 10).
struct SturmChain {
    polys: [Poly10; 11],
    lens: [usize; 11],
    count: usize,
}

impl SturmChain {
    fn poly(&self, k: usize) -> &[f64] {
        &self.polys[k][..self.lens[k]]
    }

    /// Sign changes at `x` (zeros skipped).
    fn sign_changes(&self, x: f64) -> usize {
        let mut changes = 0;
        let mut last = 0.0;
        for k in 0..self.count {
            let v = evaluate(self.poly(k), x);
            if v != 0.0 {
                if last * v < 0.0 {
                    changes += 1;
                }
                last = v;
            }
        }
        changes
    }
}

/// The real roots of `p` (degree ≤ 10) in increasing order (a root of multiplicity m once).
/// Roots are isolated by counting sign changes of the Sturm sequence, then polished by Newton
/// steps kept inside the isolating interval (bisection when a step leaves it).
pub fn real_roots(p: &Poly10) -> Vec<f64> {
    let len = trimmed_len(p);
    if len < 2 {
        return Vec::new();
    }
    let p = &p[..len];
    let degree = len - 1;
    let lead = p[degree];
    // Fujiwara's bound: every root has |x| ≤ 2·max_i |p_{d−i} / p_d|^{1/i}.
    let bound = 2.0
        * (1..=degree)
            .map(|i| (p[degree - i] / lead).abs().powf(1.0 / i as f64))
            .fold(0.0_f64, f64::max)
        + f64::MIN_POSITIVE;
    let mut chain = SturmChain {
        polys: [[0.0; 11]; 11],
        lens: [0; 11],
        count: 2,
    };
    chain.polys[0][..len].copy_from_slice(p);
    chain.lens[0] = len;
    for (k, (d, &c)) in chain.polys[1].iter_mut().zip(&p[1..]).enumerate() {
        *d = (k + 1) as f64 * c;
    }
    chain.lens[1] = trimmed_len(&chain.polys[1][..degree]);
    while chain.count < 11 {
        let n = chain.count;
        if chain.lens[n - 1] < 2 {
            break;
        }
        let mut r = [0.0; 11];
        let r_len = negated_remainder(chain.poly(n - 2), chain.poly(n - 1), &mut r);
        // A remainder that vanishes (relative to its dividend) ends the chain: the last
        // polynomial is then the greatest common divisor, and roots shared with it are multiple.
        let scale = chain
            .poly(n - 2)
            .iter()
            .fold(0.0_f64, |m, c| m.max(c.abs()));
        if r[..r_len].iter().all(|c| c.abs() <= 1e-13 * scale) {
            break;
        }
        chain.lens[n] = trimmed_len(&r[..r_len]);
        chain.polys[n] = r;
        chain.count += 1;
    }
    let derivative = chain.polys[1];
    let derivative = &derivative[..degree];

    let mut roots = Vec::new();
    let (lo, hi) = (-bound, bound);
    let mut stack = vec![(lo, hi, chain.sign_changes(lo), chain.sign_changes(hi))];
    while let Some((lo, hi, v_lo, v_hi)) = stack.pop() {
        let count = v_lo.saturating_sub(v_hi);
        if count == 0 {
            continue;
        }
        let mid = 0.5 * (lo + hi);
        if hi - lo <= 1e-14 * (1.0 + mid.abs()) {
            roots.push(mid);
            continue;
        }
        if count == 1 {
            let (f_lo, f_hi) = (evaluate(p, lo), evaluate(p, hi));
            if f_lo * f_hi <= 0.0 {
                roots.push(polish(p, derivative, lo, hi, f_lo));
                continue;
            }
        }
        let v_mid = chain.sign_changes(mid);
        stack.push((mid, hi, v_mid, v_hi));
        stack.push((lo, mid, v_lo, v_mid));
    }
    roots.sort_by(f64::total_cmp);
    roots
}

/// The root of `p` in `[lo, hi]` where `p` changes sign (`f_lo = p(lo)`): Newton steps from the
/// midpoint, each replaced by bisection when it would leave the shrinking bracket.
fn polish(p: &[f64], derivative: &[f64], mut lo: f64, mut hi: f64, f_lo: f64) -> f64 {
    let sign_lo = f_lo.signum();
    let mut x = 0.5 * (lo + hi);
    for _ in 0..100 {
        let f = evaluate(p, x);
        if f == 0.0 {
            return x;
        }
        if f.signum() == sign_lo {
            lo = x;
        } else {
            hi = x;
        }
        let df = evaluate(derivative, x);
        let newton = x - f / df;
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - x).abs() <= 1e-15 * (1.0 + x.abs()) || hi - lo <= 1e-15 * (1.0 + x.abs()) {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Coefficients of Π (x − r).
    fn from_roots(roots: &[f64]) -> Vec<f64> {
        assert!(roots.len() <= 10);
        let mut p = vec![1.0];
        for &r in roots {
            let mut next = vec![0.0; p.len() + 1];
            for (k, &c) in p.iter().enumerate() {
                next[k + 1] += c;
                next[k] -= r * c;
            }
            p = next;
        }
        p
    }

    fn padded(p: &[f64]) -> Poly10 {
        let mut out = [0.0; 11];
        out[..p.len()].copy_from_slice(p);
        out
    }

    #[test]
    fn finds_known_real_roots_and_skips_complex_ones() {
        let roots = [-3.5, -0.2, 0.001, 1.0, 7.25];
        // Times (x² + 1) and (x² − 2x + 5): two complex pairs.
        let mut p = from_roots(&roots);
        for quadratic in [[1.0, 0.0, 1.0], [5.0, -2.0, 1.0]] {
            let mut next = vec![0.0; p.len() + 2];
            for (i, &a) in p.iter().enumerate() {
                for (j, &b) in quadratic.iter().enumerate() {
                    next[i + j] += a * b;
                }
            }
            p = next;
        }
        let found = real_roots(&padded(&p));
        assert_eq!(found.len(), roots.len(), "{found:?}");
        for (f, r) in found.iter().zip(&roots) {
            assert!((f - r).abs() < 1e-10 * (1.0 + r.abs()), "{f} vs {r}");
        }
    }

    #[test]
    fn a_double_root_is_reported() {
        let found = real_roots(&padded(&from_roots(&[2.0, 2.0, -1.0])));
        assert!(found.iter().any(|r| (r + 1.0).abs() < 1e-9), "{found:?}");
        assert!(found.iter().any(|r| (r - 2.0).abs() < 1e-6), "{found:?}");
    }

    #[test]
    fn characteristic_polynomial_roots_are_the_real_eigenvalues() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..50 {
            let a = SMatrix::<f64, 10, 10>::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            let p = characteristic_polynomial_10(&a);
            assert!((p[10] - 1.0).abs() < 1e-12, "monic");
            // det(−A) = p(0).
            assert!((p[0] - (-a).determinant()).abs() < 1e-9 * (1.0 + p[0].abs()));
            let mut reference: Vec<f64> = a
                .complex_eigenvalues()
                .iter()
                .filter(|e| e.im.abs() < 1e-10)
                .map(|e| e.re)
                .collect();
            reference.sort_by(f64::total_cmp);
            let found = real_roots(&p);
            assert_eq!(found.len(), reference.len(), "{found:?} vs {reference:?}");
            for (f, r) in found.iter().zip(&reference) {
                assert!((f - r).abs() < 1e-7 * (1.0 + r.abs()), "{f} vs {r}");
            }
        }
    }
}
