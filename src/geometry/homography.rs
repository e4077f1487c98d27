//! The homography of two views of a plane (or of a camera that only rotates): the normalized DLT
//! (COLMAP's `HomographyMatrixEstimator`, minimal with four correspondences, least squares with
//! more), its transfer error, an MSAC estimator, and the decomposition of a calibrated homography
//! into rotation, translation and plane normal (Malis & Vargas 2007, as COLMAP's
//! `DecomposeHomographyMatrix` / `PoseFromHomographyMatrix`).
//!
//! Frames: `x1`, `x2` of a [`Correspondence`] are pixels in images 1 and 2, and `x2 ~ H·x1`.
//! Poses are `cam2_from_cam1`, as in [`super::essential`].

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};

use super::essential::Correspondence;
use super::fundamental::{apply_normalization, hartley_normalization, smallest_eigenvector};
use super::ransac::{bounded_msac_score, Estimator};
use super::triangulation::triangulate_two_view;

/// The two DLT rows of `x2 ~ H x1` in the nine entries of H (row-major).
fn dlt_rows(x1: &Vector3<f64>, x2: &Vector3<f64>) -> [[f64; 9]; 2] {
    let (x, y, u, v) = (x1.x, x1.y, x2.x, x2.y);
    [
        [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
        [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
    ]
}

/// Both images' normalizations and the normalized points of `correspondences`.
type Normalized = (Matrix3<f64>, Matrix3<f64>, Vec<[Vector3<f64>; 2]>);

fn normalized(correspondences: &[&Correspondence]) -> Option<Normalized> {
    let t1 = hartley_normalization(correspondences.iter().map(|c| &c.x1))?;
    let t2 = hartley_normalization(correspondences.iter().map(|c| &c.x2))?;
    let points = correspondences
        .iter()
        .map(|c| {
            [
                apply_normalization(&t1, &c.x1),
                apply_normalization(&t2, &c.x2),
            ]
        })
        .collect();
    Some((t1, t2, points))
}

/// `T2⁻¹ Ĥ T1` at unit Frobenius norm, from the entries of Ĥ.
fn denormalized(h: &[f64], t1: &Matrix3<f64>, t2: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let h = t2.try_inverse()? * Matrix3::from_fn(|i, j| h[3 * i + j]) * t1;
    let norm = h.norm();
    (norm > 0.0 && norm.is_finite()).then(|| h / norm)
}

/// The homography through exactly four correspondences: the null vector of the 8×9 DLT system,
/// the last column of the full Q of its transpose. None when three points are (nearly)
/// collinear in either image, where no unique non-singular H exists.
pub fn four_point(correspondences: &[&Correspondence]) -> Option<Matrix3<f64>> {
    if correspondences.len() != 4 {
        return None;
    }
    let (t1, t2, points) = normalized(correspondences)?;
    if !plausible_sample(&points) {
        return None;
    }
    let mut rows_t = SMatrix::<f64, 9, 8>::zeros();
    for (k, [x1, x2]) in points.iter().enumerate() {
        let [a, b] = dlt_rows(x1, x2);
        rows_t.column_mut(2 * k).copy_from_slice(&a);
        rows_t.column_mut(2 * k + 1).copy_from_slice(&b);
    }
    let qr = rows_t.qr();
    let mut q_t = SMatrix::<f64, 9, 9>::identity();
    qr.q_tr_mul(&mut q_t);
    let h: Vec<f64> = q_t.row(8).iter().copied().collect();
    denormalized(&h, &t1, &t2)
}

/// Signed areas (doubled) of the four triangles of four points, triangle k without point k.
fn triangle_areas(points: &[[Vector3<f64>; 2]], image: usize) -> [f64; 4] {
    std::array::from_fn(|skip| {
        let q: [&Vector3<f64>; 3] =
            std::array::from_fn(|i| &points[i + usize::from(i >= skip)][image]);
        (q[1] - q[0]).cross(&(q[2] - q[0])).z
    })
}

/// Whether a homography through these four (normalized) correspondences can be a plane's or a
/// rotation's: no three points (nearly) collinear in either image, where no unique non-singular
/// H exists, and every triangle's orientation kept, or every one flipped. Mixed orientations
/// mean H's vanishing line separates the samples, so that some map from behind a camera, which
/// no plane seen by both cameras (nor a rotation) gives. The check is COLMAP's too in spirit
/// (its degenerate samples fail as poor models); here they are refused before scoring, which
/// skips most random samples' 2000-match scoring pass (a third of the time of a pair).
fn plausible_sample(points: &[[Vector3<f64>; 2]]) -> bool {
    // Normalized points lie at an RMS distance of √2 from their centroid: an area of 1e-6 is
    // far below any usable sample.
    const MIN_AREA: f64 = 1e-6;
    let (a1, a2) = (triangle_areas(points, 0), triangle_areas(points, 1));
    if a1
        .iter()
        .chain(&a2)
        .any(|a| a.is_nan() || a.abs() <= MIN_AREA)
    {
        return false;
    }
    let kept = |k: usize| (a1[k] > 0.0) == (a2[k] > 0.0);
    (0..4).all(kept) || !(0..4).any(kept)
}

/// The least-squares homography of four or more correspondences: the smallest eigenvector of
/// AᵀA of the normalized DLT system. None with fewer than four or a degenerate set.
pub fn dlt(correspondences: &[&Correspondence]) -> Option<Matrix3<f64>> {
    if correspondences.len() < 4 {
        return None;
    }
    let (t1, t2, points) = normalized(correspondences)?;
    let mut normal = SMatrix::<f64, 9, 9>::zeros();
    for [x1, x2] in &points {
        for row in dlt_rows(x1, x2) {
            let row = SMatrix::<f64, 9, 1>::from(row);
            normal += row * row.transpose();
        }
    }
    let h = smallest_eigenvector(&normal)?;
    denormalized(h.as_slice(), &t1, &t2)
}

/// `|x2 − π(H·x1)|²` in pixels², COLMAP's one-sided homography residual. A point that H maps
/// to infinity gives an infinite (or NaN) error, which MSAC counts as an outlier.
pub fn squared_transfer_error(h: &Matrix3<f64>, c: &Correspondence) -> f64 {
    // Written out: MSAC evaluates it for every match in every one of up to 5295 trials.
    let (x, y) = (c.x1.x, c.x1.y);
    let inverse_w = 1.0 / (h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)]);
    let du = (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) * inverse_w - c.x2.x;
    let dv = (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) * inverse_w - c.x2.y;
    du * du + dv * dv
}

/// The homography by four-point MSAC on transfer error, new best models refit by the DLT on all
/// their inliers (COLMAP: `LORANSAC<HomographyMatrixEstimator, HomographyMatrixEstimator>`).
pub struct HomographyEstimator;

impl Estimator for HomographyEstimator {
    type Sample = Correspondence;
    type Model = Matrix3<f64>;
    const MIN_SAMPLES: usize = 4;

    fn estimate(&self, samples: &[&Correspondence]) -> Vec<Matrix3<f64>> {
        four_point(samples).into_iter().collect()
    }

    fn residuals(&self, h: &Matrix3<f64>, samples: &[Correspondence], out: &mut [f64]) {
        for (c, r) in samples.iter().zip(out) {
            *r = squared_transfer_error(h, c);
        }
    }

    fn bounded_score(
        &self,
        h: &Matrix3<f64>,
        samples: &[Correspondence],
        threshold: f64,
        bound: f64,
        _residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        bounded_msac_score(samples, threshold, bound, |c| squared_transfer_error(h, c))
    }

    fn refine(&self, _h: &Matrix3<f64>, inliers: &[&Correspondence]) -> Option<Matrix3<f64>> {
        dlt(inliers)
    }
}

/// One factorization of a calibrated homography `K2⁻¹ H K1 ~ R − t nᵀ`, COLMAP's convention:
/// the plane is `nᵀX = −d` in camera 1 (n points from the plane towards camera 1) and `t` is
/// the translation divided by d.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HomographyPose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub normal: Vector3<f64>,
}

/// Minus the (row, col) minor of a symmetric 3×3 matrix (COLMAP's `ComputeOppositeOfMinor`).
fn opposite_of_minor(m: &Matrix3<f64>, row: usize, col: usize) -> f64 {
    let (col1, col2) = (usize::from(col == 0), if col == 2 { 1 } else { 2 });
    let (row1, row2) = (usize::from(row == 0), if row == 2 { 1 } else { 2 });
    m[(row1, col2)] * m[(row2, col1)] - m[(row1, col1)] * m[(row2, col2)]
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The factorizations of `K2⁻¹ H K1` (Malis & Vargas' analytic decomposition, COLMAP's
/// `DecomposeHomographyMatrix`): one with t = 0 when the normalized homography is a rotation
/// (‖HᵀH − I‖∞ < 1e-3: a panorama), else four, of which cheirality keeps one
/// ([`pose_from_homography`]). Negative minors from noise are clamped to zero.
pub fn decompose_homography(
    h: &Matrix3<f64>,
    k1: &Matrix3<f64>,
    k2: &Matrix3<f64>,
) -> Vec<HomographyPose> {
    let Some(k2_inv) = k2.try_inverse() else {
        return Vec::new();
    };
    let mut hn = k2_inv * h * k1;
    let singular = hn.singular_values();
    let mut sorted = [singular[0], singular[1], singular[2]];
    sorted.sort_by(f64::total_cmp);
    if !(sorted[1] > 0.0 && sorted[1].is_finite()) {
        return Vec::new();
    }
    hn /= sorted[1];
    // Rotations, never reflections: det(R) has the sign of det(H) (COLMAP's comment).
    if hn.determinant() < 0.0 {
        hn = -hn;
    }
    let s = hn.transpose() * hn - Matrix3::identity();
    if s.amax() < 1e-3 {
        return vec![HomographyPose {
            rotation: hn,
            translation: Vector3::zeros(),
            normal: Vector3::zeros(),
        }];
    }
    planar_factorizations(&hn, &s)
}

/// The four (R, t, n) of a normalized, non-rotation homography `hn` with `s = hnᵀhn − I`.
fn planar_factorizations(hn: &Matrix3<f64>, s: &Matrix3<f64>) -> Vec<HomographyPose> {
    let m = |r, c| opposite_of_minor(s, r, c);
    let (m00, m11, m22) = (m(0, 0), m(1, 1), m(2, 2));
    let (rt00, rt11, rt22) = (
        m00.max(0.0).sqrt(),
        m11.max(0.0).sqrt(),
        m22.max(0.0).sqrt(),
    );
    let (e01, e02, e12) = (sign(m(0, 1)), sign(m(0, 2)), sign(m(1, 2)));
    let idx = (0..3)
        .max_by(|&a, &b| s[(a, a)].abs().total_cmp(&s[(b, b)].abs()))
        .unwrap_or(0);
    let (np1, np2) = match idx {
        0 => (
            Vector3::new(s[(0, 0)], s[(0, 1)] + rt22, s[(0, 2)] + e12 * rt11),
            Vector3::new(s[(0, 0)], s[(0, 1)] - rt22, s[(0, 2)] - e12 * rt11),
        ),
        1 => (
            Vector3::new(s[(0, 1)] + rt22, s[(1, 1)], s[(1, 2)] - e02 * rt00),
            Vector3::new(s[(0, 1)] - rt22, s[(1, 1)], s[(1, 2)] + e02 * rt00),
        ),
        _ => (
            Vector3::new(s[(0, 2)] + e01 * rt11, s[(1, 2)] + rt00, s[(2, 2)]),
            Vector3::new(s[(0, 2)] - e01 * rt11, s[(1, 2)] - rt00, s[(2, 2)]),
        ),
    };
    let trace = s.trace();
    let v = 2.0 * (1.0 + trace - m00 - m11 - m22).max(0.0).sqrt();
    let r = (2.0 + trace + v).max(0.0).sqrt();
    let n_t = (2.0 + trace - v).max(0.0).sqrt();
    let (n1, n2) = (np1.normalize(), np2.normalize());
    let esii_r = sign(s[(idx, idx)]) * r;
    let t1_star = 0.5 * n_t * (esii_r * n2 - n_t * n1);
    let t2_star = 0.5 * n_t * (esii_r * n1 - n_t * n2);
    let rotation = |t_star: &Vector3<f64>, n: &Vector3<f64>| {
        hn * (Matrix3::identity() - (2.0 / v) * t_star * n.transpose())
    };
    let (r1, r2) = (rotation(&t1_star, &n1), rotation(&t2_star, &n2));
    let (t1, t2) = (r1 * t1_star, r2 * t2_star);
    let pose = |rotation, translation, normal| HomographyPose {
        rotation,
        translation,
        normal,
    };
    let poses = vec![
        pose(r1, t1, -n1),
        pose(r1, -t1, n1),
        pose(r2, t2, -n2),
        pose(r2, -t2, n2),
    ];
    poses
        .into_iter()
        .filter(|p| {
            p.rotation
                .iter()
                .chain(p.translation.iter())
                .all(|x| x.is_finite())
        })
        .collect()
}

/// The factorization of `K2⁻¹ H K1` with the most of `correspondences` (normalized coordinates)
/// triangulated in front of both cameras, as `cam2_from_cam1` (the nearest rotation to R), with
/// that count. A panorama (t = 0) has one factorization and triangulates nothing.
pub fn pose_from_homography(
    h: &Matrix3<f64>,
    k1: &Matrix3<f64>,
    k2: &Matrix3<f64>,
    correspondences: &[&Correspondence],
) -> Option<(Isometry3<f64>, usize)> {
    let mut best: Option<(Isometry3<f64>, usize)> = None;
    for candidate in decompose_homography(h, k1, k2) {
        let rotation = UnitQuaternion::from_matrix(&candidate.rotation);
        let pose = Isometry3::from_parts(Translation3::from(candidate.translation), rotation);
        let in_front = if candidate.translation == Vector3::zeros() {
            0
        } else {
            count_in_front(&pose, correspondences)
        };
        if best.as_ref().is_none_or(|(_, count)| in_front > *count) {
            best = Some((pose, in_front));
        }
    }
    best
}

/// Correspondences triangulated in front of both cameras of `cam2_from_cam1`.
fn count_in_front(cam2_from_cam1: &Isometry3<f64>, correspondences: &[&Correspondence]) -> usize {
    correspondences
        .iter()
        .filter(|c| {
            triangulate_two_view(cam2_from_cam1, &c.x1, &c.x2)
                .is_some_and(|p| p.z > 0.0 && (cam2_from_cam1 * p).z > 0.0)
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector2};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn k(f: f64, cx: f64, cy: f64) -> Matrix3<f64> {
        Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
    }

    /// Pixel correspondences of points on the plane nᵀX = d (camera 1) seen from
    /// `cam2_from_cam1`, and the true homography K2 (R + t nᵀ/d) K1⁻¹.
    fn plane_scene(
        rng: &mut ChaCha8Rng,
        cam2_from_cam1: &Isometry3<f64>,
        normal: &Vector3<f64>,
        n: usize,
    ) -> (Matrix3<f64>, Vec<Correspondence>) {
        let (k1, k2) = (k(800.0, 320.0, 240.0), k(700.0, 400.0, 300.0));
        let (r, t) = (
            cam2_from_cam1.rotation.to_rotation_matrix().into_inner(),
            cam2_from_cam1.translation.vector,
        );
        let d = 5.0;
        let h = k2 * (r + t * normal.transpose() / d) * k1.try_inverse().unwrap();
        let correspondences = (0..n)
            .map(|_| {
                let ray = Vector3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3), 1.0);
                let p1 = ray * (d / normal.dot(&ray));
                let p2 = cam2_from_cam1 * Point3::from(p1);
                let (x1, x2) = (k1 * p1, k2 * p2.coords);
                Correspondence {
                    x1: Vector2::new(x1.x / x1.z, x1.y / x1.z),
                    x2: Vector2::new(x2.x / x2.z, x2.y / x2.z),
                }
            })
            .collect();
        (h / h.norm(), correspondences)
    }

    fn pose(rng: &mut ChaCha8Rng, translation: bool) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_euler_angles(
            rng.gen_range(-0.2..0.2),
            rng.gen_range(-0.2..0.2),
            rng.gen_range(-0.2..0.2),
        );
        let t = if translation {
            Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-0.3..0.3), 0.2)
        } else {
            Vector3::zeros()
        };
        Isometry3::from_parts(Translation3::from(t), rotation)
    }

    fn same_up_to_sign(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        let (a, b) = (a.normalize(), b.normalize());
        (a - b).norm().min((a + b).norm())
    }

    #[test]
    fn four_points_and_the_dlt_recover_h_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let truth_pose = pose(&mut rng, true);
            let (h, correspondences) = plane_scene(
                &mut rng,
                &truth_pose,
                &Vector3::new(0.1, 0.2, 1.0).normalize(),
                30,
            );
            let refs: Vec<&Correspondence> = correspondences.iter().collect();
            let minimal = four_point(&refs[..4]).expect("a plausible sample");
            assert!(same_up_to_sign(&minimal, &h) < 1e-6);
            assert!(same_up_to_sign(&dlt(&refs).unwrap(), &h) < 1e-8);
            for c in &correspondences {
                assert!(squared_transfer_error(&minimal, c) < 1e-10);
            }
        }
    }

    #[test]
    fn collinear_and_folded_samples_are_refused() {
        let c = |a: [f64; 2], b: [f64; 2]| Correspondence {
            x1: Vector2::from(a),
            x2: Vector2::from(b),
        };
        let collinear = [
            c([0.0, 0.0], [1.0, 5.0]),
            c([1.0, 1.0], [3.0, 2.0]),
            c([2.0, 2.0], [9.0, 4.0]),
            c([0.0, 5.0], [2.0, 8.0]),
        ];
        let refs: Vec<&Correspondence> = collinear.iter().collect();
        assert!(four_point(&refs).is_none());
        // A square whose image has two corners swapped: triangle orientations disagree.
        let folded = [
            c([0.0, 0.0], [0.0, 0.0]),
            c([1.0, 0.0], [1.0, 0.0]),
            c([1.0, 1.0], [0.0, 1.0]),
            c([0.0, 1.0], [1.0, 1.0]),
        ];
        let refs: Vec<&Correspondence> = folded.iter().collect();
        assert!(four_point(&refs).is_none());
        // A mirror image keeps every orientation flipped: plausible, and exact.
        let mirrored: Vec<Correspondence> = folded
            .iter()
            .map(|m| c([m.x1.x, m.x1.y], [-m.x1.x, m.x1.y]))
            .collect();
        let refs: Vec<&Correspondence> = mirrored.iter().collect();
        let h = four_point(&refs).unwrap();
        assert!(mirrored
            .iter()
            .all(|m| squared_transfer_error(&h, m) < 1e-20));
    }

    #[test]
    fn transfer_error_is_the_squared_pixel_distance() {
        let h = Matrix3::new(1.1, 0.02, 5.0, -0.03, 0.95, -2.0, 1e-4, -2e-4, 1.0);
        let c = Correspondence {
            x1: Vector2::new(100.0, 50.0),
            x2: Vector2::new(120.0, 40.0),
        };
        let p: Vector3<f64> = h * Vector3::new(100.0, 50.0, 1.0);
        let direct = (p.x / p.z - 120.0).powi(2) + (p.y / p.z - 40.0).powi(2);
        assert!((squared_transfer_error(&h, &c) - direct).abs() < 1e-9 * direct);
    }

    #[test]
    fn decomposition_recovers_pose_and_plane() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (k1, k2) = (k(800.0, 320.0, 240.0), k(700.0, 400.0, 300.0));
        for _ in 0..20 {
            let truth = pose(&mut rng, true);
            let normal =
                Vector3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3), 1.0).normalize();
            let (h, correspondences) = plane_scene(&mut rng, &truth, &normal, 50);
            let normalized: Vec<Correspondence> = correspondences
                .iter()
                .map(|c| {
                    let (a, b) = (
                        k1.try_inverse().unwrap() * c.x1.push(1.0),
                        k2.try_inverse().unwrap() * c.x2.push(1.0),
                    );
                    Correspondence {
                        x1: a.xy() / a.z,
                        x2: b.xy() / b.z,
                    }
                })
                .collect();
            let refs: Vec<&Correspondence> = normalized.iter().collect();
            // Any scale and sign of H: one factorization is the truth (t over the plane's
            // distance 5, the normal towards the camera), and cheirality picks one with every point in front. It may be the
            // other of the two physical ones (the classic two-fold ambiguity of a plane).
            let candidates = decompose_homography(&(h * -3.0), &k1, &k2);
            assert_eq!(candidates.len(), 4);
            let t_over_d = truth.translation.vector / 5.0;
            let matches_truth = |c: &HomographyPose| {
                let r = UnitQuaternion::from_matrix(&c.rotation);
                r.angle_to(&truth.rotation) < 1e-6
                    && (c.translation - t_over_d).norm() < 1e-6
                    && (c.normal + normal).norm() < 1e-6
            };
            assert!(candidates.iter().any(matches_truth), "{candidates:?}");
            let (found, in_front) = pose_from_homography(&h, &k1, &k2, &refs).unwrap();
            assert_eq!(in_front, 50);
            assert_eq!(count_in_front(&found, &refs), 50);
        }
    }

    #[test]
    fn a_rotation_decomposes_with_zero_translation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (k1, k2) = (k(800.0, 320.0, 240.0), k(700.0, 400.0, 300.0));
        let truth = pose(&mut rng, false);
        let h = k2 * truth.rotation.to_rotation_matrix().matrix() * k1.try_inverse().unwrap();
        let candidates = decompose_homography(&(h * 0.01), &k1, &k2);
        assert_eq!(candidates.len(), 1);
        assert_eq!(candidates[0].translation, Vector3::zeros());
        let (found, _) = pose_from_homography(&h, &k1, &k2, &[]).unwrap();
        assert!(found.rotation.angle_to(&truth.rotation) < 1e-9);
        assert!(decompose_homography(&Matrix3::zeros(), &k1, &k2).is_empty());
    }
}
