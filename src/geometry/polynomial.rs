//! Real eigenvalues of a small dense matrix without a full eigen decomposition: the characteristic
//! polynomial from the Hessenberg form, and its real roots by Sturm-sequence isolation with a
//! safeguarded Newton polish. The five-point solver needs only the real eigenvalues of its 10×10
//! action matrix, and the implicit-QR Schur iteration that finds all of them (complex included)
//! was its most expensive step.
//!
//! Polynomials are coefficient slices, lowest degree first: `p[0] + p[1]·x + … + p[d]·xᵈ`.

use nalgebra::SMatrix;

/// `det(λI − H)` of an upper Hessenberg matrix (entries below the subdiagonal are ignored), by
/// expanding along the last column of each leading principal block: with `p_k` the polynomial of
/// the leading k×k block, `p_k = (λ − h_kk)·p_{k−1} − Σ_{i<k} h_ik·(h_{i+1,i}⋯h_{k,k−1})·p_{i−1}`.
fn hessenberg_characteristic_polynomial<const N: usize>(h: &SMatrix<f64, N, N>) -> Vec<f64> {
    // p[k] has degree k; stored padded to N + 1 coefficients.
    let mut p = vec![vec![0.0; N + 1]; N + 1];
    p[0][0] = 1.0;
    for k in 1..=N {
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
    p.swap_remove(N)
}

/// The characteristic polynomial `det(λI − A)` of a square matrix (monic, degree N), through the
/// Householder reduction of A to Hessenberg form (a similarity, so the polynomial is the same).
pub fn characteristic_polynomial_10(a: &SMatrix<f64, 10, 10>) -> Vec<f64> {
    hessenberg_characteristic_polynomial(&a.hessenberg().h())
}

/// `p(x)` by Horner's rule.
fn evaluate(p: &[f64], x: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &c| acc * x + c)
}

/// `p` without leading coefficients that are negligible next to its largest one.
fn trimmed(p: &[f64]) -> &[f64] {
    let scale = p.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
    let mut degree = p.len();
    while degree > 0 && p[degree - 1].abs() <= 1e-13 * scale {
        degree -= 1;
    }
    &p[..degree]
}

/// The remainder of `a / b` (`b` trimmed, non-empty).
fn remainder(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut r = a.to_vec();
    let db = b.len() - 1;
    let lead = b[db];
    while r.len() > db {
        let top = r.len() - 1;
        let q = r[top] / lead;
        for (k, &bk) in b.iter().enumerate() {
            r[top - db + k] -= q * bk;
        }
        r.pop();
    }
    r
}

/// Sign changes of the Sturm sequence at `x` (zeros skipped).
fn sign_changes(chain: &[Vec<f64>], x: f64) -> usize {
    let mut changes = 0;
    let mut last = 0.0;
    for s in chain {
        let v = evaluate(s, x);
        if v != 0.0 {
            if last * v < 0.0 {
                changes += 1;
            }
            last = v;
        }
    }
    changes
}

/// The real roots of `p` in increasing order (a root of multiplicity m once). Roots are isolated
/// by counting sign changes of the Sturm sequence p, p′, −rem(p, p′), …, then polished by Newton
/// steps kept inside the isolating interval (bisection when a step leaves it).
pub fn real_roots(p: &[f64]) -> Vec<f64> {
    let p = trimmed(p);
    if p.len() < 2 {
        return Vec::new();
    }
    let degree = p.len() - 1;
    let lead = p[degree];
    // Fujiwara's bound: every root has |x| ≤ 2·max_i |p_{d−i} / p_d|^{1/i}.
    let bound = 2.0
        * (1..=degree)
            .map(|i| (p[degree - i] / lead).abs().powf(1.0 / i as f64))
            .fold(0.0_f64, f64::max)
        + f64::MIN_POSITIVE;
    let derivative: Vec<f64> = (1..=degree).map(|k| k as f64 * p[k]).collect();
    let mut chain = vec![p.to_vec(), derivative.clone()];
    loop {
        let last = &chain[chain.len() - 1];
        let b = trimmed(last);
        if b.len() < 2 {
            break;
        }
        let r: Vec<f64> = remainder(&chain[chain.len() - 2], b)
            .iter()
            .map(|c| -c)
            .collect();
        // A remainder that vanishes (relative to its dividend) ends the chain: b is then the
        // greatest common divisor and roots of p shared with it are multiple roots.
        let scale = chain[chain.len() - 2]
            .iter()
            .fold(0.0_f64, |m, c| m.max(c.abs()));
        if r.iter().all(|c| c.abs() <= 1e-13 * scale) {
            break;
        }
        chain.push(trimmed(&r).to_vec());
    }

    let mut roots = Vec::new();
    let (lo, hi) = (-bound, bound);
    let mut stack = vec![(lo, hi, sign_changes(&chain, lo), sign_changes(&chain, hi))];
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
                roots.push(polish(p, &derivative, lo, hi, f_lo));
                continue;
            }
        }
        let v_mid = sign_changes(&chain, mid);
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
        let found = real_roots(&p);
        assert_eq!(found.len(), roots.len(), "{found:?}");
        for (f, r) in found.iter().zip(&roots) {
            assert!((f - r).abs() < 1e-10 * (1.0 + r.abs()), "{f} vs {r}");
        }
    }

    #[test]
    fn a_double_root_is_reported() {
        let found = real_roots(&from_roots(&[2.0, 2.0, -1.0]));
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
