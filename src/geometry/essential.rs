//! The calibrated relative pose of two views: the five-point essential-matrix solver (Stewénius,
//! Engels & Nistér 2006, "Recent developments on direct relative orientation"), Sampson error,
//! decomposition with cheirality, and an MSAC estimator over normalized correspondences.
//!
//! Frames: `x1`, `x2` are undistorted normalized image points (z = 1) in cameras 1 and 2; the pose
//! is `cam2_from_cam1` with `x2 ~ R·x1_3d + t`, so `x2ᵀ E x1 = 0` for `E = [t]× R`.

use nalgebra::{
    Isometry3, Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector2, Vector3,
};

use super::polynomial::{characteristic_polynomial_10, real_roots};
use super::ransac::{bounded_msac_score, Estimator};
use super::triangulation::triangulate_two_view;

/// One correspondence in normalized image coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    pub x1: Vector2<f64>,
    pub x2: Vector2<f64>,
}

/// Monomials of degree ≤ 3 in (x, y, z) in the order the elimination needs: the 10 cubics first,
/// then the 10-element basis `[x², xy, xz, y², yz, z², x, y, z, 1]` of the quotient ring.
const MONOMIALS: [[u8; 3]; 20] = [
    [3, 0, 0],
    [2, 1, 0],
    [2, 0, 1],
    [1, 2, 0],
    [1, 1, 1],
    [1, 0, 2],
    [0, 3, 0],
    [0, 2, 1],
    [0, 1, 2],
    [0, 0, 3],
    [2, 0, 0],
    [1, 1, 0],
    [1, 0, 1],
    [0, 2, 0],
    [0, 1, 1],
    [0, 0, 2],
    [1, 0, 0],
    [0, 1, 0],
    [0, 0, 1],
    [0, 0, 0],
];

/// `PRODUCT[i][j]`: the index in [`MONOMIALS`] of the product of monomials i and j, or `NONE`
/// when its degree exceeds 3 (never needed: the products formed below stay within degree 3).
/// A table built at compile time, so that [`Poly::mul`] does no search in its inner loop (it is
/// called about 80 times per five-point solve, and an image pair takes hundreds of solves).
const PRODUCT: [[u8; 20]; 20] = product_table();
const NONE: u8 = u8::MAX;

const fn product_table() -> [[u8; 20]; 20] {
    let mut table = [[NONE; 20]; 20];
    let mut i = 0;
    while i < 20 {
        let mut j = 0;
        while j < 20 {
            let (a, b) = (MONOMIALS[i], MONOMIALS[j]);
            let sum = [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
            let mut k = 0;
            while k < 20 {
                let m = MONOMIALS[k];
                if m[0] == sum[0] && m[1] == sum[1] && m[2] == sum[2] {
                    table[i][j] = k as u8;
                }
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    table
}

/// A polynomial in (x, y, z) of degree ≤ 3, dense over [`MONOMIALS`].
#[derive(Clone, Copy)]
struct Poly([f64; 20]);

impl Poly {
    fn zero() -> Self {
        Poly([0.0; 20])
    }

    /// `a·x + b·y + c·z + d`.
    fn linear(a: f64, b: f64, c: f64, d: f64) -> Self {
        let mut p = Poly::zero();
        p.0[16] = a;
        p.0[17] = b;
        p.0[18] = c;
        p.0[19] = d;
        p
    }

    fn mul(&self, other: &Poly) -> Poly {
        let mut out = Poly::zero();
        for (i, &a) in self.0.iter().enumerate() {
            if a == 0.0 {
                continue;
            }
            for (j, &b) in other.0.iter().enumerate() {
                if b == 0.0 {
                    continue;
                }
                let k = PRODUCT[i][j];
                debug_assert!(
                    k != NONE,
                    "degree > 3 never arises from products of E entries"
                );
                out.0[usize::from(k)] += a * b;
            }
        }
        out
    }

    fn add(&self, other: &Poly) -> Poly {
        let mut out = *self;
        out.0.iter_mut().zip(other.0).for_each(|(a, b)| *a += b);
        out
    }

    fn scale(&self, s: f64) -> Poly {
        let mut out = *self;
        out.0.iter_mut().for_each(|a| *a *= s);
        out
    }
}

/// The essential matrices (up to 10) through exactly five correspondences.
pub fn five_point(correspondences: &[Correspondence; 5]) -> Vec<Matrix3<f64>> {
    // Each correspondence gives one linear equation in the 9 entries of E (row-major): the
    // columns of the 9×5 matrix Cᵀ.
    let mut constraints_t = SMatrix::<f64, 9, 5>::zeros();
    for (column, c) in correspondences.iter().enumerate() {
        let (a, b) = (c.x1.push(1.0), c.x2.push(1.0));
        for i in 0..3 {
            for j in 0..3 {
                constraints_t[(3 * i + j, column)] = b[i] * a[j];
            }
        }
    }
    // The 4-dimensional null space of C: the last 4 columns of the full Q of Cᵀ = QR (rows 5..9
    // of Qᵀ), an orthonormal basis as the SVD's right singular vectors are, at a fraction of the
    // cost. A rank-deficient sample gives a tiny R diagonal and no solutions.
    let qr = constraints_t.qr();
    let r_diagonal = qr.r().diagonal();
    let largest = r_diagonal.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if largest.is_nan() || largest <= 0.0 || r_diagonal.iter().any(|v| v.abs() <= 1e-12 * largest) {
        return Vec::new();
    }
    let mut q_t = SMatrix::<f64, 9, 9>::identity();
    qr.q_tr_mul(&mut q_t);
    let basis: [Matrix3<f64>; 4] =
        std::array::from_fn(|k| Matrix3::from_fn(|i, j| q_t[(5 + k, 3 * i + j)]));
    let (bx, by, bz, bw) = (basis[0], basis[1], basis[2], basis[3]);

    // E(x, y, z) = x·X + y·Y + z·Z + W, entry by entry.
    let e: [[Poly; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| Poly::linear(bx[(i, j)], by[(i, j)], bz[(i, j)], bw[(i, j)]))
    });

    // det(E) = 0 and 2·E·Eᵀ·E − tr(E·Eᵀ)·E = 0: ten cubic equations.
    let mut equations = Vec::with_capacity(10);
    let det = e[0][0]
        .mul(
            &e[1][1]
                .mul(&e[2][2])
                .add(&e[1][2].mul(&e[2][1]).scale(-1.0)),
        )
        .add(
            &e[0][1].mul(
                &e[1][2]
                    .mul(&e[2][0])
                    .add(&e[1][0].mul(&e[2][2]).scale(-1.0)),
            ),
        )
        .add(
            &e[0][2].mul(
                &e[1][0]
                    .mul(&e[2][1])
                    .add(&e[1][1].mul(&e[2][0]).scale(-1.0)),
            ),
        );
    equations.push(det);
    let eet: [[Poly; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| (0..3).fold(Poly::zero(), |acc, k| acc.add(&e[i][k].mul(&e[j][k]))))
    });
    let trace = eet[0][0].add(&eet[1][1]).add(&eet[2][2]);
    for (eet_row, e_row) in eet.iter().zip(&e) {
        for (j, e_ij) in e_row.iter().enumerate() {
            let eet_e = (0..3).fold(Poly::zero(), |acc, k| acc.add(&eet_row[k].mul(&e[k][j])));
            equations.push(eet_e.scale(2.0).add(&trace.mul(e_ij).scale(-1.0)));
        }
    }

    // Gauss–Jordan on the cubic columns leaves [I | B]; B gives the action matrix of x.
    let mut m = SMatrix::<f64, 10, 20>::zeros();
    for (row, equation) in equations.iter().enumerate() {
        for col in 0..20 {
            m[(row, col)] = equation.0[col];
        }
    }
    for col in 0..10 {
        let pivot = (col..10)
            .max_by(|&a, &b| m[(a, col)].abs().total_cmp(&m[(b, col)].abs()))
            .unwrap_or(col);
        if m[(pivot, col)].abs() < 1e-14 {
            return Vec::new();
        }
        m.swap_rows(col, pivot);
        let p = m[(col, col)];
        for k in 0..20 {
            m[(col, k)] /= p;
        }
        for row in 0..10 {
            if row != col {
                let factor = m[(row, col)];
                if factor != 0.0 {
                    for k in 0..20 {
                        m[(row, k)] -= factor * m[(col, k)];
                    }
                }
            }
        }
    }
    // x·basis: x·[x², xy, xz, y², yz, z²] are the cubics x³, x²y, x²z, xy², xyz, xz² (rows 0..6 of
    // the reduced system); x·[x, y, z, 1] = [x², xy, xz, x] stay in the basis.
    let mut action = SMatrix::<f64, 10, 10>::zeros();
    for row in 0..6 {
        for k in 0..10 {
            action[(row, k)] = -m[(row, 10 + k)];
        }
    }
    action[(6, 0)] = 1.0;
    action[(7, 1)] = 1.0;
    action[(8, 2)] = 1.0;
    action[(9, 6)] = 1.0;

    let mut solutions = Vec::new();
    // Only real eigenvalues give essential matrices: the real roots of the characteristic
    // polynomial (Sturm isolation) instead of a complex Schur decomposition of A.
    for x in real_roots(&characteristic_polynomial_10(&action)) {
        // The eigenvector is the basis evaluated at the root, v = [x², xy, xz, y², yz, z², x, y,
        // z, 1] with x = λ (rows 6..10 of A say exactly that). Rows 0..6 of (A − λI)·v = 0 are
        // then six linear equations in u = (y², yz, z², y, z): a 6×5 least-squares solve by QR
        // instead of the null vector of the 10×10 A − λI by SVD, several times cheaper.
        let mut lhs = SMatrix::<f64, 6, 5>::zeros();
        let mut rhs = SVector::<f64, 6>::zeros();
        for r in 0..6 {
            let a = |k: usize| action[(r, k)];
            let delta = |k: usize| if r == k { 1.0 } else { 0.0 };
            lhs[(r, 0)] = a(3) - x * delta(3);
            lhs[(r, 1)] = a(4) - x * delta(4);
            lhs[(r, 2)] = a(5) - x * delta(5);
            lhs[(r, 3)] = x * a(1) + a(7) - x * x * delta(1);
            lhs[(r, 4)] = x * a(2) + a(8) - x * x * delta(2);
            rhs[r] = -(a(0) * x * x + a(6) * x + a(9) - x * x * x * delta(0));
        }
        let qr = lhs.qr();
        let Some(u) = qr.r().solve_upper_triangular(&(qr.q().transpose() * rhs)) else {
            continue;
        };
        if !u.iter().all(|c| c.is_finite()) {
            continue;
        }
        let (y, z) = (u[3], u[4]);
        let essential = bx * x + by * y + bz * z + bw;
        let norm = essential.norm();
        if norm > 0.0 && norm.is_finite() {
            solutions.push(essential / norm);
        }
    }
    solutions
}

/// Squared Sampson error of a correspondence under E (normalized units squared).
pub fn squared_sampson_error(essential: &Matrix3<f64>, c: &Correspondence) -> f64 {
    sampson_residual(essential, c).powi(2)
}

/// The four (R, t) factorizations of E, t of unit length.
pub fn decompose_essential(essential: &Matrix3<f64>) -> [(Matrix3<f64>, Vector3<f64>); 4] {
    let svd = essential.svd(true, true);
    let mut u = svd.u.unwrap_or_else(Matrix3::identity);
    let mut v_t = svd.v_t.unwrap_or_else(Matrix3::identity);
    // The smallest singular value's index: that column of U is the translation direction.
    let smallest = (0..3)
        .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
        .unwrap_or(2);
    // Reorder so the null direction is last.
    if smallest != 2 {
        u.swap_columns(smallest, 2);
        v_t.swap_rows(smallest, 2);
    }
    if u.determinant() < 0.0 {
        u = -u;
    }
    if v_t.determinant() < 0.0 {
        v_t = -v_t;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let r1 = u * w * v_t;
    let r2 = u * w.transpose() * v_t;
    let t: Vector3<f64> = u.column(2).into();
    [(r1, t), (r1, -t), (r2, t), (r2, -t)]
}

/// The factorization with the most correspondences triangulated in front of both cameras (and
/// that count). Points at infinity or behind a camera do not count.
pub fn pose_from_essential(
    essential: &Matrix3<f64>,
    correspondences: &[&Correspondence],
) -> (Isometry3<f64>, usize) {
    let mut best = (Isometry3::identity(), 0);
    for (rotation, translation) in decompose_essential(essential) {
        let rotation = UnitQuaternion::from_matrix(&rotation);
        let cam2_from_cam1 = Isometry3::from_parts(Translation3::from(translation), rotation);
        let in_front = correspondences
            .iter()
            .filter(|c| {
                triangulate_two_view(&cam2_from_cam1, &c.x1, &c.x2)
                    .is_some_and(|point1| point1.z > 0.0 && (cam2_from_cam1 * point1).z > 0.0)
            })
            .count();
        if in_front > best.1 {
            best = (cam2_from_cam1, in_front);
        }
    }
    best
}

/// The relative pose `cam2_from_cam1` (unit translation) by five-point MSAC on Sampson error.
pub struct EssentialEstimator;

impl Estimator for EssentialEstimator {
    type Sample = Correspondence;
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 5;

    fn estimate(&self, samples: &[&Correspondence]) -> Vec<Matrix3<f64>> {
        let five: [Correspondence; 5] = std::array::from_fn(|i| *samples[i]);
        five_point(&five)
    }

    fn residuals(&self, essential: &Matrix3<f64>, samples: &[Correspondence], out: &mut [f64]) {
        for (c, r) in samples.iter().zip(out) {
            *r = squared_sampson_error(essential, c);
        }
    }

    /// Stops at the first sample that takes the partial cost to `bound`: most RANSAC models are
    /// worse than the best one long before the last correspondence.
    fn bounded_score(
        &self,
        essential: &Matrix3<f64>,
        samples: &[Correspondence],
        threshold: f64,
        bound: f64,
        _residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        bounded_msac_score(samples, threshold, bound, |c| {
            squared_sampson_error(essential, c)
        })
    }

    fn refine(
        &self,
        essential: &Matrix3<f64>,
        inliers: &[&Correspondence],
    ) -> Option<Matrix3<f64>> {
        let (pose, in_front) = pose_from_essential(essential, inliers);
        (in_front >= Self::MIN_SAMPLES)
            .then(|| essential_from_pose(&refine_relative_pose(&pose, inliers)))
    }
}

/// `[t]× R`.
pub fn essential_from_pose(cam2_from_cam1: &Isometry3<f64>) -> Matrix3<f64> {
    let t = cam2_from_cam1.translation.vector;
    let skew = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    skew * cam2_from_cam1.rotation.to_rotation_matrix().matrix()
}

/// Signed Sampson error `x2ᵀE x1 / ‖(E x1)₁,₂, (Eᵀx2)₁,₂‖`: its first-order distance to the
/// epipolar constraint. A degenerate E (zero denominator) gives an enormous error.
fn sampson_residual(essential: &Matrix3<f64>, c: &Correspondence) -> f64 {
    let (x1, x2) = (c.x1.push(1.0), c.x2.push(1.0));
    let e_x1 = essential * x1;
    let et_x2 = essential.transpose() * x2;
    let denominator = e_x1.x * e_x1.x + e_x1.y * e_x1.y + et_x2.x * et_x2.x + et_x2.y * et_x2.y;
    x2.dot(&e_x1) / denominator.max(f64::MIN_POSITIVE).sqrt()
}

/// Levenberg–Marquardt iterations of the Sampson refinement; the cost settles in a handful.
const REFINE_ITERATIONS: usize = 20;

/// Least-squares refinement of a relative pose on the Sampson error of `correspondences`
/// (5 degrees of freedom: rotation, and the translation direction on the unit sphere), as COLMAP
/// refines its essential matrices. Numeric central-difference Jacobian; the problem is tiny.
pub fn refine_relative_pose(
    cam2_from_cam1: &Isometry3<f64>,
    correspondences: &[&Correspondence],
) -> Isometry3<f64> {
    let residuals = |pose: &Isometry3<f64>| -> Vec<f64> {
        let e = essential_from_pose(pose);
        correspondences
            .iter()
            .map(|c| sampson_residual(&e, c))
            .collect()
    };
    let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let perturb = |pose: &Isometry3<f64>, delta: &SVector<f64, 5>| -> Isometry3<f64> {
        let t = pose.translation.vector.normalize();
        // Two tangent directions of the unit sphere at t.
        let helper = if t.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let b1 = t.cross(&helper).normalize();
        let b2 = t.cross(&b1);
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(delta[0], delta[1], delta[2]))
            * pose.rotation;
        let translation = (t + b1 * delta[3] + b2 * delta[4]).normalize();
        Isometry3::from_parts(Translation3::from(translation), rotation)
    };
    let mut pose = *cam2_from_cam1;
    let mut r = residuals(&pose);
    let mut current = cost(&r);
    let mut lambda = 1e-4;
    for _ in 0..REFINE_ITERATIONS {
        let n = r.len();
        let mut jacobian = nalgebra::DMatrix::<f64>::zeros(n, 5);
        let h = 1e-7;
        for k in 0..5 {
            let mut delta = SVector::<f64, 5>::zeros();
            delta[k] = h;
            let plus = residuals(&perturb(&pose, &delta));
            delta[k] = -h;
            let minus = residuals(&perturb(&pose, &delta));
            for i in 0..n {
                jacobian[(i, k)] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        let jtj: SMatrix<f64, 5, 5> = (jacobian.transpose() * &jacobian)
            .fixed_view::<5, 5>(0, 0)
            .into_owned();
        let jtr: SVector<f64, 5> = (jacobian.transpose() * nalgebra::DVector::from_vec(r.clone()))
            .fixed_rows::<5>(0)
            .into_owned();
        let mut improved = false;
        for _ in 0..10 {
            let damped = jtj + SMatrix::<f64, 5, 5>::from_diagonal(&jtj.diagonal()) * lambda;
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = perturb(&pose, &step);
            let candidate_r = residuals(&candidate);
            let candidate_cost = cost(&candidate_r);
            if candidate_cost < current {
                let relative_decrease = (current - candidate_cost) / current.max(f64::MIN_POSITIVE);
                pose = candidate;
                r = candidate_r;
                current = candidate_cost;
                lambda = (lambda * 0.1).max(1e-12);
                improved = relative_decrease > 1e-10;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ransac::{ransac, RansacOptions};
    use nalgebra::Point3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn scene(rng: &mut ChaCha8Rng, n: usize) -> (Isometry3<f64>, Vec<Correspondence>) {
        let rotation = UnitQuaternion::from_euler_angles(
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
        );
        let translation =
            Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-0.3..0.3), 0.2).normalize();
        let cam2_from_cam1 = Isometry3::from_parts(Translation3::from(translation), rotation);
        let correspondences = (0..n)
            .map(|_| {
                let p1 = Point3::new(
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(4.0..8.0),
                );
                let p2 = cam2_from_cam1 * p1;
                Correspondence {
                    x1: Vector2::new(p1.x / p1.z, p1.y / p1.z),
                    x2: Vector2::new(p2.x / p2.z, p2.y / p2.z),
                }
            })
            .collect();
        (cam2_from_cam1, correspondences)
    }

    #[test]
    fn five_points_give_the_true_essential_matrix_among_the_roots() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let (truth, correspondences) = scene(&mut rng, 5);
            let five: [Correspondence; 5] = std::array::from_fn(|i| correspondences[i]);
            let solutions = five_point(&five);
            assert!(!solutions.is_empty() && solutions.len() <= 10);
            let true_e = essential_from_pose(&truth).normalize();
            let best = solutions
                .iter()
                .map(|e| (e - true_e).norm().min((e + true_e).norm()))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-6, "closest root is {best} away");
            for e in &solutions {
                for c in &five {
                    assert!(squared_sampson_error(e, c) < 1e-18);
                }
            }
        }
    }

    #[test]
    fn msac_recovers_the_pose_among_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (truth, mut correspondences) = scene(&mut rng, 200);
        let focal = 500.0;
        for (i, c) in correspondences.iter_mut().enumerate() {
            c.x2 += Vector2::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5)) / focal;
            if i % 4 == 0 {
                c.x2 = Vector2::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5));
            }
        }
        let options = RansacOptions {
            max_error: 1.0 / focal,
            seed: 5,
            ..Default::default()
        };
        let report = ransac(&EssentialEstimator, &correspondences, &options).unwrap();
        assert!(report.num_inliers >= 145, "{} inliers", report.num_inliers);
        let inliers: Vec<&Correspondence> = correspondences
            .iter()
            .zip(&report.inliers)
            .filter(|(_, &b)| b)
            .map(|(c, _)| c)
            .collect();
        let (pose, in_front) = pose_from_essential(&report.model, &inliers);
        assert!(in_front >= inliers.len() - 2);
        let rotation_error = pose.rotation.angle_to(&truth.rotation).to_degrees();
        let direction_error = pose
            .translation
            .vector
            .angle(&truth.translation.vector)
            .to_degrees();
        assert!(rotation_error < 0.1, "rotation error {rotation_error}°");
        assert!(
            direction_error < 1.0,
            "translation direction error {direction_error}°"
        );
    }

    #[test]
    fn early_exit_score_equals_the_full_msac_score() {
        use crate::geometry::ransac::{msac_score, Estimator};
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (_, mut correspondences) = scene(&mut rng, 120);
        for c in correspondences.iter_mut().step_by(3) {
            c.x2 = Vector2::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5));
        }
        let threshold = (2.0_f64 / 500.0).powi(2);
        let mut residuals = vec![0.0; correspondences.len()];
        let mut exits = 0;
        for k in 0..20 {
            let five: [Correspondence; 5] = std::array::from_fn(|i| correspondences[5 * k + i]);
            for e in five_point(&five) {
                EssentialEstimator.residuals(&e, &correspondences, &mut residuals);
                let full = msac_score(&residuals, threshold);
                for bound in [f64::INFINITY, full.0, full.0 * 1.0001, full.0 * 0.5] {
                    let early = EssentialEstimator.bounded_score(
                        &e,
                        &correspondences,
                        threshold,
                        bound,
                        &mut [],
                    );
                    if full.0 < bound {
                        assert_eq!(early, Some(full), "bit for bit, bound {bound}");
                    } else {
                        assert_eq!(early, None);
                        exits += 1;
                    }
                }
            }
        }
        assert!(exits > 20);
    }
}
