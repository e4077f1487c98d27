//! Exact per-face classes of SPEC §6: collinear, needle, cap, as independent flags with the
//! definitions of CGAL 5.5's PMP predicates (`is_degenerate_triangle_face`,
//! `is_needle_triangle_face`, `is_cap_triangle_face`), which CGAL evaluates exactly through its
//! filtered kernel. Here each test runs in f64 with a forward error bound and falls back to exact
//! dyadic arithmetic (big integers) only when the f64 value is too close to call, so the answer
//! is exact for every input and borderline faces cannot flip on rounding.
//!
//! With s₀, s₁, s₂ the exact squared edge lengths:
//! - needle: min s = 0, or max s ≥ t·min s with t = ratio² rounded to f64 (CGAL squares the
//!   ratio in double too);
//! - cap: every s > 0 and some corner, with edge vectors u, v, has u·v ≤ 0 and
//!   (u·v)² ≥ c·|u|²·|v|², c = cos² of the threshold angle rounded to f64 (for a threshold below
//!   90°, whose cosine is positive: u·v ≤ 0 or (u·v)² ≤ c·|u|²·|v|²).

use std::cmp::Ordering;

use num_bigint::BigInt;

use super::quality::is_collinear_exact;

/// The independent classes of one face (a face can be needle and cap at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct FaceFlags {
    /// The three points are exactly collinear (zero area; includes repeated points).
    pub collinear: bool,
    /// Longest / shortest edge ≥ the needle ratio, or a zero-length edge.
    pub needle: bool,
    /// Largest angle ≥ the cap angle; never with a zero-length edge.
    pub cap: bool,
}

impl FaceFlags {
    /// Whether any class applies.
    pub fn any(&self) -> bool {
        self.collinear || self.needle || self.cap
    }
}

/// The thresholds of [`classify_face`] in the form the predicates use them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceThresholds {
    /// needle ratio², rounded to f64.
    needle_sq: f64,
    /// cos(cap angle), as given.
    cap_cos: f64,
    /// cos², rounded to f64.
    cap_cos_sq: f64,
}

impl FaceThresholds {
    /// `needle_ratio`: longest/shortest edge (dimensionless); `cap_cos`: cosine of the cap angle
    /// (cos 160° for SPEC §6), the same value handed to CGAL.
    pub fn new(needle_ratio: f64, cap_cos: f64) -> Self {
        Self {
            needle_sq: needle_ratio * needle_ratio,
            cap_cos,
            cap_cos_sq: cap_cos * cap_cos,
        }
    }
}

/// The exact classes of triangle `p`.
pub fn classify_face(p: [[f64; 3]; 3], th: &FaceThresholds) -> FaceFlags {
    classify_face_counted(p, th).0
}

/// [`classify_face`] and whether the exact fallback was needed (the f64 filter could not decide:
/// a face within rounding of a threshold, or coordinates outside the filter's safe range).
pub fn classify_face_counted(p: [[f64; 3]; 3], th: &FaceThresholds) -> (FaceFlags, bool) {
    // Shewchuk's orient2d (robust) is exact unless its products underflow, which the range
    // check of the filter rules out; outside it the cross product is evaluated exactly here.
    let filtered = classify_filtered(p, th);
    let collinear = if filtered.is_some() {
        is_collinear_exact(p)
    } else {
        collinear_exact_dyadic(p)
    };
    let ((needle, cap), exact) = match filtered {
        Some(f) => (f, false),
        None => (classify_exact(p, th), true),
    };
    (
        FaceFlags {
            collinear,
            needle,
            cap,
        },
        exact,
    )
}

/// Relative slack of the f64 filter: the true error of these degree-≤4 expressions is a few
/// units of 2⁻⁵³; 64·2⁻⁵² leaves a wide margin and still decides all but borderline faces.
const REL: f64 = 64.0 * f64::EPSILON;

/// Edge vectors e_k = p_{k+1} − p_k as CGAL orders its squared lengths (|p−q|², |q−r|², |r−p|²).
fn edges(p: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|k| {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
    })
}

/// f64 decision, `None` when too close to call or out of the range where the relative error
/// bounds hold (no underflow or overflow in products of up to four differences).
fn classify_filtered(p: [[f64; 3]; 3], th: &FaceThresholds) -> Option<(bool, bool)> {
    let e = edges(p);
    let in_range = |x: f64| x == 0.0 || (1e-60..=1e60).contains(&x.abs());
    let safe = e.iter().flatten().all(|&x| in_range(x))
        && th.needle_sq.is_finite()
        && th.needle_sq <= 1e100;
    if !safe {
        return None;
    }
    let s = e.map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    // Within the range a squared length is 0 exactly when its differences are.
    let any_zero = s.contains(&0.0);
    let needle = if any_zero {
        true
    } else {
        let max = s.iter().cloned().fold(0.0, f64::max);
        let min = s.iter().cloned().fold(f64::INFINITY, f64::min);
        let rhs = th.needle_sq * min;
        if max > rhs * (1.0 + REL) {
            true
        } else if max < rhs * (1.0 - REL) {
            false
        } else {
            return None;
        }
    };
    if any_zero {
        return Some((needle, false));
    }
    let mut cap = false;
    for k in 0..3 {
        // Corner at p_{k+1}: u = e_{k+1} (out), v = −e_k (in); |u|² = s_{k+1}, |v|² = s_k.
        let (u, v) = (e[(k + 1) % 3], e[k].map(|x| -x));
        let dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let mag = (u[0] * v[0]).abs() + (u[1] * v[1]).abs() + (u[2] * v[2]).abs();
        let err = REL * mag;
        let rhs = th.cap_cos_sq * s[(k + 1) % 3] * s[k];
        let lo2 = (dot.abs() - err).max(0.0).powi(2) * (1.0 - REL);
        let hi2 = (dot.abs() + err).powi(2) * (1.0 + REL);
        let (sq_ge, sq_le) = (
            // Some(true/false) when (u·v)² ≥ rhs, resp. ≤ rhs, is decided.
            if lo2 > rhs * (1.0 + REL) {
                Some(true)
            } else if hi2 < rhs * (1.0 - REL) {
                Some(false)
            } else {
                None
            },
            if hi2 < rhs * (1.0 - REL) {
                Some(true)
            } else if lo2 > rhs * (1.0 + REL) {
                Some(false)
            } else {
                None
            },
        );
        // A corner near 90° (|u·v| within the error) is still decided when (u·v)² is
        // clearly below c·|u|²·|v|², whatever the sign of u·v.
        let corner = if th.cap_cos <= 0.0 {
            if dot > err || sq_ge == Some(false) {
                Some(false)
            } else if dot < -err {
                sq_ge
            } else {
                None
            }
        } else if dot < -err || sq_le == Some(true) {
            Some(true)
        } else if dot > err {
            sq_le
        } else {
            None
        };
        match corner {
            Some(true) => cap = true,
            Some(false) => {}
            None => return None,
        }
    }
    Some((needle, cap))
}

/// A dyadic rational m·2^e, exact for every f64 and closed under +, −, ×.
#[derive(Debug, Clone)]
struct Dyadic {
    m: BigInt,
    e: i64,
}

impl Dyadic {
    fn from_f64(x: f64) -> Self {
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as i64;
        let frac = bits & ((1u64 << 52) - 1);
        let (mant, e) = if exp == 0 {
            (frac, -1074)
        } else {
            (frac | (1u64 << 52), exp - 1075)
        };
        let m = BigInt::from(mant);
        Self {
            m: if x.is_sign_negative() { -m } else { m },
            e,
        }
    }

    fn zero() -> Self {
        Self {
            m: BigInt::from(0),
            e: 0,
        }
    }

    /// Both mantissas over the smaller exponent.
    fn aligned(&self, other: &Self) -> (BigInt, BigInt, i64) {
        let e = self.e.min(other.e);
        (
            &self.m << (self.e - e) as usize,
            &other.m << (other.e - e) as usize,
            e,
        )
    }

    fn add(&self, other: &Self) -> Self {
        let (a, b, e) = self.aligned(other);
        Self { m: a + b, e }
    }

    fn sub(&self, other: &Self) -> Self {
        let (a, b, e) = self.aligned(other);
        Self { m: a - b, e }
    }

    fn mul(&self, other: &Self) -> Self {
        Self {
            m: &self.m * &other.m,
            e: self.e + other.e,
        }
    }

    fn cmp(&self, other: &Self) -> Ordering {
        let (a, b, _) = self.aligned(other);
        a.cmp(&b)
    }

    fn sign(&self) -> Ordering {
        self.m.cmp(&BigInt::from(0))
    }
}

/// Whether (p1 − p0) × (p2 − p0) is exactly zero.
fn collinear_exact_dyadic(p: [[f64; 3]; 3]) -> bool {
    let q = p.map(|v| v.map(Dyadic::from_f64));
    let a = [0, 1, 2].map(|c| q[1][c].sub(&q[0][c]));
    let b = [0, 1, 2].map(|c| q[2][c].sub(&q[0][c]));
    (0..3).all(|c| {
        let (i, j) = ((c + 1) % 3, (c + 2) % 3);
        a[i].mul(&b[j]).cmp(&a[j].mul(&b[i])) == Ordering::Equal
    })
}

fn classify_exact(p: [[f64; 3]; 3], th: &FaceThresholds) -> (bool, bool) {
    let q = p.map(|v| v.map(Dyadic::from_f64));
    let e: Vec<[Dyadic; 3]> = (0..3)
        .map(|k| [0, 1, 2].map(|c| q[(k + 1) % 3][c].sub(&q[k][c])))
        .collect();
    let dot = |u: &[Dyadic; 3], v: &[Dyadic; 3]| {
        (0..3).fold(Dyadic::zero(), |acc, c| acc.add(&u[c].mul(&v[c])))
    };
    let s: Vec<Dyadic> = e.iter().map(|v| dot(v, v)).collect();
    let any_zero = s.iter().any(|x| x.sign() == Ordering::Equal);
    let needle = any_zero || {
        let max = s
            .iter()
            .max_by(|a, b| a.cmp(b))
            .cloned()
            .unwrap_or_else(Dyadic::zero);
        let min = s
            .iter()
            .min_by(|a, b| a.cmp(b))
            .cloned()
            .unwrap_or_else(Dyadic::zero);
        max.cmp(&Dyadic::from_f64(th.needle_sq).mul(&min)) != Ordering::Less
    };
    if any_zero {
        return (needle, false);
    }
    let c = Dyadic::from_f64(th.cap_cos_sq);
    let cap = (0..3).any(|k| {
        let u = &e[(k + 1) % 3];
        let v = e[k].clone().map(|x| Dyadic::zero().sub(&x));
        let d = dot(u, &v);
        let rhs = c.mul(&s[(k + 1) % 3]).mul(&s[k]);
        let sq = d.mul(&d);
        if th.cap_cos <= 0.0 {
            d.sign() != Ordering::Greater && sq.cmp(&rhs) != Ordering::Less
        } else {
            d.sign() != Ordering::Greater || sq.cmp(&rhs) != Ordering::Greater
        }
    });
    (needle, cap)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn th() -> FaceThresholds {
        FaceThresholds::new(10.0, 160f64.to_radians().cos())
    }

    #[test]
    fn exact_and_filtered_agree_on_clear_cases() {
        let faces = [
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.8, 0.0]],
            [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [5.0, 0.05, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.01, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
            [[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        ];
        for p in faces {
            let filtered = classify_filtered(p, &th());
            let exact = classify_exact(p, &th());
            if let Some(f) = filtered {
                assert_eq!(f, exact, "{p:?}");
            }
        }
        assert_eq!(classify_exact(faces[0], &th()), (false, false));
        assert_eq!(classify_exact(faces[2], &th()), (false, true));
        assert_eq!(classify_exact(faces[3], &th()), (true, false));
        assert_eq!(classify_exact(faces[4], &th()), (true, false));
    }

    #[test]
    fn ratio_exactly_at_threshold_is_a_needle() {
        // Edges 1, 10 and √101: max²/min² = 101 ≥ 100, and with a ratio of √101 rounded, the
        // exact path decides the tie that f64 cannot.
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 10.0, 0.0]];
        let t = FaceThresholds::new(101f64.sqrt(), -1.0);
        let (flags, exact) = classify_face_counted(p, &t);
        assert!(exact);
        let r2 = 101f64.sqrt() * 101f64.sqrt();
        assert_eq!(flags.needle, 101.0 >= r2);
        // A right angle against a 90° cap threshold (cos 0): u·v = 0 ≤ 0 and 0 ≥ 0: a cap.
        let t = FaceThresholds::new(1e3, 0.0);
        let (flags, exact) = classify_face_counted(p, &t);
        assert!(exact && flags.cap);
    }

    #[test]
    fn tiny_and_huge_coordinates_use_the_exact_path() {
        for s in [1e-200, 1e200] {
            let p = [[0.0, 0.0, 0.0], [s, 0.0, 0.0], [0.5 * s, 0.001 * s, 0.0]];
            let (flags, exact) = classify_face_counted(p, &th());
            assert!(exact);
            assert!(flags.cap && !flags.needle && !flags.collinear, "{s}");
            let flat = [[0.0, 0.0, 0.0], [s, 0.0, 0.0], [3.0 * s, 0.0, 0.0]];
            assert!(classify_face(flat, &th()).collinear, "{s}");
        }
    }
}
