//! The fundamental matrix of two uncalibrated views: the seven-point solver (the minimal one, as
//! COLMAP's `FundamentalMatrixSevenPointEstimator`), the normalized eight-point least-squares fit
//! (Hartley 1997, COLMAP's `FundamentalMatrixEightPointEstimator`) and its robust, Sampson-
//! reweighted refit, and an MSAC estimator over pixel correspondences (Sampson error, from
//! [`super::essential`]). The same linear fit, projected to essential matrices, is the cheap
//! local refit of E's MSAC ([`LinearRefitEssentialEstimator`]).
//!
//! Frames: `x1`, `x2` of a [`Correspondence`] are pixel coordinates in images 1 and 2 (here not
//! normalized ones, unlike in [`super::essential`]; E's refits take normalized ones); F
//! satisfies `x2ᵀ F x1 = 0`, COLMAP's orientation. Matrices are returned at unit Frobenius norm.

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

use super::essential::{squared_sampson_error, Correspondence, EssentialEstimator};
use super::polynomial::real_roots;
use super::ransac::{bounded_msac_score, Estimator};

/// The similarity `T` that moves `points` to their centroid and scales them to an RMS distance
/// of √2 from it (Hartley's normalization, as COLMAP's `CenterAndNormalizeImagePoints`): it
/// makes the linear systems of the DLT-type solvers well conditioned in pixel coordinates.
/// `None` when the points coincide or are not finite.
pub fn hartley_normalization<'a>(
    points: impl Iterator<Item = &'a Vector2<f64>> + Clone,
) -> Option<Matrix3<f64>> {
    let (sum, count) = points
        .clone()
        .fold((Vector2::zeros(), 0usize), |(s, n), p| (s + p, n + 1));
    if count == 0 {
        return None;
    }
    let centroid = sum / count as f64;
    let mean_square = points.map(|p| (p - centroid).norm_squared()).sum::<f64>() / count as f64;
    let scale = (2.0 / mean_square).sqrt();
    (scale.is_finite() && centroid.iter().all(|c| c.is_finite())).then(|| {
        Matrix3::new(
            scale,
            0.0,
            -scale * centroid.x,
            0.0,
            scale,
            -scale * centroid.y,
            0.0,
            0.0,
            1.0,
        )
    })
}

/// `T·x` for a normalization `T` of the form [`hartley_normalization`] returns.
pub fn apply_normalization(t: &Matrix3<f64>, x: &Vector2<f64>) -> Vector3<f64> {
    Vector3::new(
        t[(0, 0)] * x.x + t[(0, 2)],
        t[(1, 1)] * x.y + t[(1, 2)],
        1.0,
    )
}

/// The row of the epipolar constraint `x2ᵀ F x1 = 0` in the nine entries of F (row-major).
fn epipolar_row(x1: &Vector3<f64>, x2: &Vector3<f64>) -> [f64; 9] {
    std::array::from_fn(|k| x2[k / 3] * x1[k % 3])
}

/// The normalizations of both images' points of `correspondences`.
fn normalizations(correspondences: &[&Correspondence]) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    Some((
        hartley_normalization(correspondences.iter().map(|c| &c.x1))?,
        hartley_normalization(correspondences.iter().map(|c| &c.x2))?,
    ))
}

/// F of pixel coordinates from F̂ of normalized ones, `T2ᵀ F̂ T1`, at unit norm.
fn denormalized(f: &Matrix3<f64>, t1: &Matrix3<f64>, t2: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let f = t2.transpose() * f * t1;
    let norm = f.norm();
    (norm > 0.0 && norm.is_finite()).then(|| f / norm)
}

/// The fundamental matrices (1 or 3) through exactly seven correspondences: the two-dimensional
/// null space F = F₂ + λ(F₁ − F₂) of the constraints, with λ a real root of the cubic
/// det(F) = 0. Rank 2 holds by construction. None for a degenerate sample.
pub fn seven_point(correspondences: &[&Correspondence]) -> Vec<Matrix3<f64>> {
    let seven = &correspondences[..correspondences.len().min(7)];
    let Some((t1, t2)) = normalizations(seven).filter(|_| seven.len() == 7) else {
        return Vec::new();
    };
    let mut constraints_t = SMatrix::<f64, 9, 7>::zeros();
    for (column, c) in seven.iter().enumerate() {
        let row = epipolar_row(
            &apply_normalization(&t1, &c.x1),
            &apply_normalization(&t2, &c.x2),
        );
        constraints_t.column_mut(column).copy_from_slice(&row);
    }
    // Null space as in `five_point`: the last two columns of the full Q of Cᵀ = QR.
    let qr = constraints_t.qr();
    let r_diagonal = qr.r().diagonal();
    let largest = r_diagonal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if largest.is_nan() || largest <= 0.0 || r_diagonal.iter().any(|v| v.abs() <= 1e-12 * largest) {
        return Vec::new();
    }
    let mut q_t = SMatrix::<f64, 9, 9>::identity();
    qr.q_tr_mul(&mut q_t);
    let f1 = Matrix3::from_fn(|i, j| q_t[(7, 3 * i + j)]);
    let f2 = Matrix3::from_fn(|i, j| q_t[(8, 3 * i + j)]);
    let d = f1 - f2;
    cubic_roots(&f2, &d)
        .into_iter()
        .filter_map(|lambda| denormalized(&(f2 + d * lambda), &t1, &t2))
        .collect()
}

/// Real roots λ of det(A + λD) = 0, a cubic found exactly by interpolating the determinant at
/// λ = 0, 1, −1, 2.
fn cubic_roots(a: &Matrix3<f64>, d: &Matrix3<f64>) -> Vec<f64> {
    let det = |lambda: f64| (a + d * lambda).determinant();
    let (p0, p1, pm1, p2) = (det(0.0), det(1.0), det(-1.0), det(2.0));
    let c2 = 0.5 * (p1 + pm1) - p0;
    let odd = 0.5 * (p1 - pm1); // c1 + c3
    let c3 = (p2 - p0 - 4.0 * c2 - 2.0 * odd) / 6.0;
    let c1 = odd - c3;
    let mut poly = [0.0; 11];
    poly[..4].copy_from_slice(&[p0, c1, c2, c3]);
    if poly.iter().any(|c| !c.is_finite()) {
        return Vec::new();
    }
    real_roots(&poly)
}

/// The least-squares fundamental matrix of eight or more correspondences (normalized eight-point
/// algorithm): the smallest eigenvector of AᵀA in Hartley-normalized coordinates, projected to
/// rank 2 by zeroing its smallest singular value. None with fewer than eight or a degenerate set.
pub fn eight_point(correspondences: &[&Correspondence]) -> Option<Matrix3<f64>> {
    if correspondences.len() < 8 {
        return None;
    }
    let (t1, t2) = normalizations(correspondences)?;
    weighted_eight_point(correspondences, &vec![1.0; correspondences.len()], &t1, &t2)
}

/// Reweighting rounds of [`refine_fundamental`]; the weights settle in a few.
const REFINE_ROUNDS: usize = 4;

/// Cauchy scale of [`refine_fundamental`] in robust standard deviations of the Sampson distance.
const CAUCHY_SCALE: f64 = 2.5;

/// The eight-point fit with weight `weights[i]` on correspondence i's squared algebraic
/// residual (normalized coordinates `t1`, `t2`), rank 2 enforced, at unit norm.
fn weighted_eight_point(
    correspondences: &[&Correspondence],
    weights: &[f64],
    t1: &Matrix3<f64>,
    t2: &Matrix3<f64>,
) -> Option<Matrix3<f64>> {
    let mut normal = SMatrix::<f64, 9, 9>::zeros();
    for (c, &w) in correspondences.iter().zip(weights) {
        let row = SMatrix::<f64, 9, 1>::from(epipolar_row(
            &apply_normalization(t1, &c.x1),
            &apply_normalization(t2, &c.x2),
        ));
        normal += row * row.transpose() * w;
    }
    let f = smallest_eigenvector(&normal)?;
    let svd = Matrix3::from_fn(|i, j| f[3 * i + j]).svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut s = svd.singular_values;
    let smallest = s.imin();
    s[smallest] = 0.0;
    denormalized(&(u * Matrix3::from_diagonal(&s) * v_t), t1, t2)
}

/// The weights that turn the algebraic residual of `f` into a Sampson error (1/|∇ε|², with
/// ε = x2ᵀ F x1 over the four pixel coordinates) under a Cauchy loss at [`CAUCHY_SCALE`] robust
/// standard deviations (1.4826 · median Sampson distance), scaled to at most 1.
fn robust_sampson_weights(f: &Matrix3<f64>, correspondences: &[&Correspondence]) -> Vec<f64> {
    let errors: Vec<f64> = correspondences
        .iter()
        .map(|c| squared_sampson_error(f, c))
        .collect();
    let mut distances: Vec<f64> = errors.iter().map(|e| e.sqrt()).collect();
    distances.sort_by(f64::total_cmp);
    let sigma = (1.4826 * distances[distances.len() / 2]).max(1e-9);
    let c2 = (CAUCHY_SCALE * sigma).powi(2);
    let mut weights: Vec<f64> = correspondences
        .iter()
        .zip(&errors)
        .map(|(c, e)| {
            let (fx1, ftx2) = (f * c.x1.push(1.0), f.transpose() * c.x2.push(1.0));
            let gradient2 = fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y;
            let w = 1.0 / (gradient2.max(f64::MIN_POSITIVE) * (1.0 + e / c2));
            if w.is_finite() {
                w
            } else {
                0.0
            }
        })
        .collect();
    let largest = weights.iter().fold(0.0_f64, |m, &w| m.max(w));
    if largest > 0.0 {
        weights.iter_mut().for_each(|w| *w /= largest);
    }
    weights
}

/// The robust least-squares F of eight or more correspondences: the eight-point fit, then
/// [`REFINE_ROUNDS`] eight-point fits reweighted by [`robust_sampson_weights`]. Why not the
/// plain eight-point fit, as COLMAP's local optimization: MSAC's inliers of an F include the
/// outliers that fall within `max_error` of their epipolar line (about 1% of all outliers at
/// 4 px, the band is that wide), and a handful of them moves the plain fit well off: on
/// synthetic pairs (600 matches, 0.5 px noise, 30% outliers) the final F's Sampson RMS on the
/// noise-free matches was 0.37–0.39 px with plain refits, 0.07–0.12 px reweighted, against
/// 0.05–0.10 px for a plain fit of the true matches alone.
pub fn refine_fundamental(correspondences: &[&Correspondence]) -> Option<Matrix3<f64>> {
    robust_epipolar_fit(correspondences, |f| Some(*f))
}

/// [`refine_fundamental`] for an essential matrix of normalized coordinates: every fit projected
/// to the nearest essential matrix ([`nearest_essential`]). A cheap local optimization for
/// E's MSAC (the five-point solver takes exactly five; COLMAP runs it on all inliers).
pub fn refine_essential(correspondences: &[&Correspondence]) -> Option<Matrix3<f64>> {
    robust_epipolar_fit(correspondences, nearest_essential)
}

/// The reweighted eight-point fits of [`refine_fundamental`], each fit passed through `project`.
fn robust_epipolar_fit(
    correspondences: &[&Correspondence],
    project: impl Fn(&Matrix3<f64>) -> Option<Matrix3<f64>>,
) -> Option<Matrix3<f64>> {
    if correspondences.len() < 8 {
        return None;
    }
    let (t1, t2) = normalizations(correspondences)?;
    let mut weights = vec![1.0; correspondences.len()];
    let mut f = project(&weighted_eight_point(correspondences, &weights, &t1, &t2)?)?;
    for _ in 0..REFINE_ROUNDS {
        weights = robust_sampson_weights(&f, correspondences);
        f = project(&weighted_eight_point(correspondences, &weights, &t1, &t2)?)?;
    }
    Some(f)
}

/// The essential matrix nearest to `m` in Frobenius norm: singular values (1, 1, 0), at unit
/// norm. None when `m` has rank < 2.
pub fn nearest_essential(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    let smallest = s.imin();
    let second = (0..3)
        .filter(|&k| k != smallest)
        .map(|k| s[k])
        .fold(f64::INFINITY, f64::min);
    if second.is_nan() || second <= 1e-12 * s.max() {
        return None;
    }
    let mut diagonal = Vector3::repeat(1.0);
    diagonal[smallest] = 0.0;
    Some(u * Matrix3::from_diagonal(&diagonal) * v_t / std::f64::consts::SQRT_2)
}

/// The essential matrix by five-point MSAC as [`EssentialEstimator`], but with
/// [`refine_essential`] as its refit: the local optimization runs once per new best model, and
/// `EssentialEstimator`'s Levenberg–Marquardt refit (pose from cheirality, numeric Jacobian)
/// made it 50 ms of a 2000-match pair's 90 ms. Polish the final model with `EssentialEstimator`.
pub struct LinearRefitEssentialEstimator;

impl Estimator for LinearRefitEssentialEstimator {
    type Sample = Correspondence;
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = EssentialEstimator::MIN_SAMPLES;

    fn estimate(&self, samples: &[&Correspondence]) -> Vec<Matrix3<f64>> {
        EssentialEstimator.estimate(samples)
    }

    fn residuals(&self, e: &Matrix3<f64>, samples: &[Correspondence], out: &mut [f64]) {
        EssentialEstimator.residuals(e, samples, out);
    }

    fn bounded_score(
        &self,
        e: &Matrix3<f64>,
        samples: &[Correspondence],
        threshold: f64,
        bound: f64,
        residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        EssentialEstimator.bounded_score(e, samples, threshold, bound, residuals)
    }

    fn refine(&self, _e: &Matrix3<f64>, inliers: &[&Correspondence]) -> Option<Matrix3<f64>> {
        refine_essential(inliers)
    }
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 9×9 matrix (the least-squares
/// null vector of the DLT systems). None when it is not finite.
pub fn smallest_eigenvector(normal: &SMatrix<f64, 9, 9>) -> Option<SMatrix<f64, 9, 1>> {
    if !normal.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eigen = normal.symmetric_eigen();
    let smallest = eigen.eigenvalues.imin();
    let v: SMatrix<f64, 9, 1> = eigen.eigenvectors.column(smallest).into_owned();
    (v.iter().all(|x| x.is_finite()) && v.norm() > 0.0).then_some(v)
}

/// The fundamental matrix by seven-point MSAC on squared Sampson error in pixels², each new
/// best model refit on its inliers by [`refine_fundamental`] (the local optimization of
/// [`super::lo_msac`], or the final refit of [`super::ransac::ransac`]).
pub struct FundamentalEstimator;

impl Estimator for FundamentalEstimator {
    type Sample = Correspondence;
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 7;

    fn estimate(&self, samples: &[&Correspondence]) -> Vec<Matrix3<f64>> {
        seven_point(samples)
    }

    fn residuals(&self, f: &Matrix3<f64>, samples: &[Correspondence], out: &mut [f64]) {
        for (c, r) in samples.iter().zip(out) {
            *r = squared_sampson_error(f, c);
        }
    }

    /// Stops once the partial cost reaches `bound`, as `EssentialEstimator` does.
    fn bounded_score(
        &self,
        f: &Matrix3<f64>,
        samples: &[Correspondence],
        threshold: f64,
        bound: f64,
        _residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        bounded_msac_score(samples, threshold, bound, |c| squared_sampson_error(f, c))
    }

    fn refine(&self, _f: &Matrix3<f64>, inliers: &[&Correspondence]) -> Option<Matrix3<f64>> {
        refine_fundamental(inliers)
    }
}

/// `K2⁻ᵀ E K1⁻¹`: the fundamental matrix of pixels from an essential matrix of normalized
/// coordinates and the two calibration matrices (unit norm). None when a K is singular.
pub fn fundamental_from_essential(
    essential: &Matrix3<f64>,
    k1: &Matrix3<f64>,
    k2: &Matrix3<f64>,
) -> Option<Matrix3<f64>> {
    let f = k2.try_inverse()?.transpose() * essential * k1.try_inverse()?;
    let norm = f.norm();
    (norm > 0.0 && norm.is_finite()).then(|| f / norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Pixel correspondences of random points seen by two cameras (K, identity) and (K, R, t).
    fn scene(rng: &mut ChaCha8Rng, n: usize) -> (Matrix3<f64>, Vec<Correspondence>) {
        let k = Matrix3::new(800.0, 0.0, 320.0, 0.0, 800.0, 240.0, 0.0, 0.0, 1.0);
        let r = nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.05);
        let t = Vector3::new(1.0, 0.2, 0.1);
        let skew = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
        let f = fundamental_from_essential(&(skew * r.matrix()), &k, &k).unwrap();
        let project = |p: Vector3<f64>| {
            let x = k * p;
            Vector2::new(x.x / x.z, x.y / x.z)
        };
        let correspondences = (0..n)
            .map(|_| {
                let p = Vector3::new(
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(4.0..8.0),
                );
                Correspondence {
                    x1: project(p),
                    x2: project(r * p + t),
                }
            })
            .collect();
        (f, correspondences)
    }

    fn same_up_to_sign(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        let (a, b) = (a.normalize(), b.normalize());
        (a - b).norm().min((a + b).norm())
    }

    #[test]
    fn seven_points_give_the_true_f_among_the_roots() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let (truth, correspondences) = scene(&mut rng, 7);
            let refs: Vec<&Correspondence> = correspondences.iter().collect();
            let solutions = seven_point(&refs);
            assert!(!solutions.is_empty() && solutions.len() <= 3);
            let best = solutions
                .iter()
                .map(|f| same_up_to_sign(f, &truth))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-6, "closest root is {best} away");
            for f in &solutions {
                assert!(f.determinant().abs() < 1e-9, "rank 2");
                for c in &correspondences {
                    assert!(squared_sampson_error(f, c) < 1e-12);
                }
            }
        }
    }

    #[test]
    fn eight_points_recover_f_exactly_and_refuse_degenerate_sets() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (truth, correspondences) = scene(&mut rng, 50);
        let refs: Vec<&Correspondence> = correspondences.iter().collect();
        let f = eight_point(&refs).unwrap();
        assert!(same_up_to_sign(&f, &truth) < 1e-8);
        assert!(eight_point(&refs[..7]).is_none());
        let same = vec![refs[0]; 9];
        assert!(eight_point(&same).is_none(), "coincident points");
        assert!(seven_point(&same[..7]).is_empty());
    }

    /// (Its purpose, resisting outliers inside the 4 px band, is checked on the scenes of
    /// `features::verify`'s tests.)
    #[test]
    fn the_reweighted_fit_is_exact_on_exact_data_and_rank_2() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (truth, clean) = scene(&mut rng, 100);
        let refs: Vec<&Correspondence> = clean.iter().collect();
        let f = refine_fundamental(&refs).unwrap();
        assert!(same_up_to_sign(&f, &truth) < 1e-8);
        assert!(f.determinant().abs() < 1e-12);
        assert!(refine_fundamental(&refs[..7]).is_none());
    }

    #[test]
    fn essential_refits_are_essential() {
        let e =
            nearest_essential(&Matrix3::new(1.0, 0.2, 0.0, 0.1, 0.9, 0.3, 0.0, 0.1, 0.05)).unwrap();
        let s = e.singular_values();
        let mut s = [s[0], s[1], s[2]];
        s.sort_by(f64::total_cmp);
        assert!(
            s[0].abs() < 1e-12 && (s[1] - s[2]).abs() < 1e-12 && (e.norm() - 1.0).abs() < 1e-12
        );
        assert!(nearest_essential(&Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 0.0))).is_none());
    }
}
