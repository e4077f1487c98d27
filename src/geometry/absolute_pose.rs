//! The absolute pose of a calibrated camera from 2D–3D correspondences: the Lambda Twist P3P
//! solver (Persson & Nordberg, ECCV 2018, from the `lambda-twist` crate) inside MSAC on pixel
//! reprojection error, then Levenberg–Marquardt on the inliers. The global mapper registers with
//! it the images that the global stages dropped, as COLMAP's incremental mapper does in
//! `RegisterNextImage`.
//!
//! Frames: the pose is `cam_from_world`, `x_cam = R·x_world + t` (COLMAP's).

use cv_core::nalgebra as cv_na;
use cv_core::sample_consensus::Estimator as _;
use cv_core::{FeatureWorldMatch, WorldPoint, WorldToCamera};
use lambda_twist::LambdaTwist;
use nalgebra::{
    Isometry3, Matrix2, Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, Translation3,
    UnitQuaternion, Vector2, Vector3, Vector6,
};

use super::ransac::{bounded_msac_score, msac_score, ransac, Estimator, RansacOptions};
use crate::camera::Camera;

/// A world point and where one image observed it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseCorrespondence {
    pub point_world: Vector3<f64>,
    /// Unit bearing of the observation in the camera frame ([`Camera::unproject`] of `pixel`).
    pub bearing: Vector3<f64>,
    pub pixel: Vector2<f64>,
}

impl PoseCorrespondence {
    pub fn new(camera: &Camera, pixel: Vector2<f64>, point_world: Vector3<f64>) -> Self {
        PoseCorrespondence {
            point_world,
            bearing: camera.unproject(pixel),
            pixel,
        }
    }
}

/// The poses (up to 4) that put three world points on their bearings, in front of the camera.
/// lambda-twist speaks cv-core's older nalgebra: values cross as plain `f64`s.
pub fn p3p(samples: [&PoseCorrespondence; 3]) -> Vec<Isometry3<f64>> {
    let matches = samples.map(|s| {
        let (b, p) = (s.bearing, s.point_world);
        FeatureWorldMatch(
            cv_na::Unit::new_normalize(cv_na::Vector3::new(b.x, b.y, b.z)),
            WorldPoint(cv_na::Vector4::new(p.x, p.y, p.z, 1.0)),
        )
    });
    LambdaTwist::new()
        .estimate(matches.into_iter())
        .into_iter()
        .map(|WorldToCamera(pose)| {
            let (r, t) = (pose.rotation.matrix(), pose.translation.vector);
            let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| r[(i, j)]));
            let rotation = UnitQuaternion::from_rotation_matrix(&rotation);
            Isometry3::from_parts(Translation3::new(t.x, t.y, t.z), rotation)
        })
        // A degenerate sample (collinear points, coincident bearings) yields NaNs, not no root.
        .filter(|pose| pose.to_homogeneous().iter().all(|v| v.is_finite()))
        .collect()
}

/// Squared pixel reprojection error of `c` under `cam_from_world`. A point at or behind the
/// camera, or a non-finite projection, gets `f64::MAX` (COLMAP's residual for such points).
pub fn squared_reprojection_error(
    camera: &Camera,
    cam_from_world: &Isometry3<f64>,
    c: &PoseCorrespondence,
) -> f64 {
    let point_cam = cam_from_world.rotation * c.point_world + cam_from_world.translation.vector;
    camera
        .project(point_cam)
        .map(|pixel| (pixel - c.pixel).norm_squared())
        .filter(|r| r.is_finite())
        .unwrap_or(f64::MAX)
}

/// `cam_from_world` by P3P MSAC on squared pixel reprojection error through `camera`.
pub struct AbsolutePoseEstimator<'a> {
    pub camera: &'a Camera,
}

impl Estimator for AbsolutePoseEstimator<'_> {
    type Sample = PoseCorrespondence;
    type Model = Isometry3<f64>;
    const MIN_SAMPLES: usize = 3;

    fn estimate(&self, samples: &[&PoseCorrespondence]) -> Vec<Isometry3<f64>> {
        p3p([samples[0], samples[1], samples[2]])
    }

    fn residuals(&self, pose: &Isometry3<f64>, samples: &[PoseCorrespondence], out: &mut [f64]) {
        for (c, r) in samples.iter().zip(out) {
            *r = squared_reprojection_error(self.camera, pose, c);
        }
    }

    /// Stops once the partial cost reaches `bound`: up to 4 roots per trial and thousands of
    /// trials at low inlier ratios, most of them beaten long before the last correspondence.
    fn bounded_score(
        &self,
        pose: &Isometry3<f64>,
        samples: &[PoseCorrespondence],
        threshold: f64,
        bound: f64,
        _residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        bounded_msac_score(samples, threshold, bound, |c| {
            squared_reprojection_error(self.camera, pose, c)
        })
    }

    fn refine(
        &self,
        pose: &Isometry3<f64>,
        inliers: &[&PoseCorrespondence],
    ) -> Option<Isometry3<f64>> {
        (inliers.len() >= Self::MIN_SAMPLES)
            .then(|| refine_absolute_pose(self.camera, pose, inliers))
    }
}

/// Options of [`estimate_absolute_pose`]; defaults follow COLMAP 3.8's image registration.
#[derive(Clone, Debug)]
pub struct AbsolutePoseOptions {
    /// Inlier threshold on the reprojection error, pixels (COLMAP `abs_pose_max_error`, 12).
    pub max_error_px: f64,
    /// Fewest inliers for a pose, count (COLMAP `abs_pose_min_num_inliers`, 30).
    pub min_inliers: usize,
    /// Smallest inlier fraction of all correspondences for a pose, 0–1 (COLMAP
    /// `abs_pose_min_inlier_ratio`, 0.25). COLMAP only caps its trial count with it; here it is
    /// also a floor on the result, so that a pose resting on a quarter of its matches is refused.
    pub min_inlier_ratio: f64,
    /// Bounds on the MSAC trial count (COLMAP `RegisterNextImage`: 100 and 10000; P3P is cheap
    /// and an early stop risks a wrong registration).
    pub min_trials: usize,
    pub max_trials: usize,
    /// Probability, 0–1, that an all-inlier sample was drawn when MSAC stops: 0.9999, this
    /// crate's `RansacOptions` default. COLMAP's `RegisterNextImage` uses 0.99999 (its
    /// `RANSACOptions` default is 0.99); at these trial counts the difference is a few hundred.
    pub confidence: f64,
    /// Seed of the MSAC sampler: the same seed and input give the same pose.
    pub seed: u64,
}

impl Default for AbsolutePoseOptions {
    fn default() -> Self {
        AbsolutePoseOptions {
            max_error_px: 12.0,
            min_inliers: 30,
            min_inlier_ratio: 0.25,
            min_trials: 100,
            max_trials: 10_000,
            confidence: 0.9999,
            seed: 0,
        }
    }
}

/// A registered image's pose and which correspondences support it.
#[derive(Clone, Debug)]
pub struct AbsolutePose {
    pub cam_from_world: Isometry3<f64>,
    /// `inliers[i]`: correspondence i reprojects within `max_error_px` under the final pose.
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
}

/// Most rounds of "refine on the inliers, recount them" after MSAC's own: a refined pose admits
/// points the minimal one missed, and the reported pose should be fitted to the reported inliers.
/// The set settles in one or two.
const POLISH_ROUNDS: usize = 4;

/// The camera's pose from pixel observations `pixels[i]` of `points_world[i]`, or `None` when the
/// slices differ in length, `camera` has the wrong parameter count, or fewer than
/// `min_inliers` / `min_inlier_ratio` of the correspondences survive.
pub fn estimate_absolute_pose(
    camera: &Camera,
    pixels: &[Vector2<f64>],
    points_world: &[Vector3<f64>],
    options: &AbsolutePoseOptions,
) -> Option<AbsolutePose> {
    if pixels.len() != points_world.len() || camera.params.len() != camera.model.num_params() {
        return None;
    }
    let samples: Vec<PoseCorrespondence> = pixels
        .iter()
        .zip(points_world)
        .map(|(&pixel, &point)| PoseCorrespondence::new(camera, pixel, point))
        .collect();
    let estimator = AbsolutePoseEstimator { camera };
    let ransac_options = RansacOptions {
        max_error: options.max_error_px,
        confidence: options.confidence,
        min_trials: options.min_trials,
        max_trials: options.max_trials,
        seed: options.seed,
    };
    let report = ransac(&estimator, &samples, &ransac_options)?;
    let threshold = options.max_error_px * options.max_error_px;
    let mut residuals = vec![0.0; samples.len()];
    estimator.residuals(&report.model, &samples, &mut residuals);
    let (mut pose, mut cost, mut inliers) = (
        report.model,
        msac_score(&residuals, threshold).0,
        report.inliers,
    );
    for _ in 0..POLISH_ROUNDS {
        let support: Vec<&PoseCorrespondence> = samples
            .iter()
            .zip(&inliers)
            .filter(|(_, &b)| b)
            .map(|(c, _)| c)
            .collect();
        let Some(refined) = estimator.refine(&pose, &support) else {
            break;
        };
        estimator.residuals(&refined, &samples, &mut residuals);
        let refined_cost = msac_score(&residuals, threshold).0;
        if refined_cost > cost {
            break;
        }
        let refined_inliers: Vec<bool> = residuals.iter().map(|&r| r <= threshold).collect();
        let settled = refined_inliers == inliers;
        (pose, cost, inliers) = (refined, refined_cost, refined_inliers);
        if settled {
            break;
        }
    }
    let num_inliers = inliers.iter().filter(|&&b| b).count();
    let enough = num_inliers >= options.min_inliers
        && num_inliers as f64 >= options.min_inlier_ratio * samples.len() as f64;
    enough.then_some(AbsolutePose {
        cam_from_world: pose,
        inliers,
        num_inliers,
    })
}

/// Most Levenberg–Marquardt iterations of [`refine_absolute_pose`]; it stops sooner once a step
/// gains under 1e-10 of the cost, as it does within a few from a P3P pose.
const REFINE_ITERATIONS: usize = 10;

/// `cam_from_world` refined by Levenberg–Marquardt on the squared pixel reprojection error of
/// `correspondences` (6 dof; no robust loss: the callers pass inliers). The Jacobian is analytic
/// but for the distortion's 2×2 block, which is differenced: every camera model gets one.
pub fn refine_absolute_pose(
    camera: &Camera,
    cam_from_world: &Isometry3<f64>,
    correspondences: &[&PoseCorrespondence],
) -> Isometry3<f64> {
    let cost = |pose: &Isometry3<f64>| -> f64 {
        correspondences
            .iter()
            .map(|c| squared_reprojection_error(camera, pose, c))
            .sum()
    };
    let mut pose = *cam_from_world;
    let mut current = cost(&pose);
    let mut lambda = 1e-4;
    for _ in 0..REFINE_ITERATIONS {
        let (mut jtj, mut jtr) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
        for c in correspondences {
            if let Some((r, j)) = linearize(camera, &pose, c) {
                jtj += j.transpose() * j;
                jtr += j.transpose() * r;
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let damped = jtj + Matrix6::from_diagonal(&jtj.diagonal()) * lambda;
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = perturb(&pose, &step);
            let candidate_cost = cost(&candidate);
            if candidate_cost < current {
                let relative_decrease = (current - candidate_cost) / current.max(f64::MIN_POSITIVE);
                (pose, current) = (candidate, candidate_cost);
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

/// The pose after the step `delta` = (ω, v) in the camera frame, x_cam ← exp(ω)·x_cam + v: the
/// Jacobian of x_cam in the step is then [−[x_cam]× | I], free of the world's scale and origin.
fn perturb(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let step = Isometry3::new(
        delta.fixed_rows::<3>(3).into(),
        delta.fixed_rows::<3>(0).into(),
    );
    step * pose
}

/// The pixel residual of `c` and its 2×6 Jacobian in the camera-frame step of
/// [`refine_absolute_pose`]; `None` for a point at or behind the camera.
fn linearize(
    camera: &Camera,
    pose: &Isometry3<f64>,
    c: &PoseCorrespondence,
) -> Option<(Vector2<f64>, SMatrix<f64, 2, 6>)> {
    let p = pose.rotation * c.point_world + pose.translation.vector;
    if p.z <= f64::EPSILON {
        return None;
    }
    let normalized = Vector2::new(p.x / p.z, p.y / p.z);
    let residual = camera.normalized_to_image(normalized) - c.pixel;
    let (fx, fy) = camera.focal();
    let (z, z2) = (p.z, p.z * p.z);
    let d_normalized = Matrix2x3::new(1.0 / z, 0.0, -p.x / z2, 0.0, 1.0 / z, -p.y / z2);
    let d_distorted = if camera.model.has_distortion() {
        let h = 1e-6;
        let column = |e: Vector2<f64>| {
            (camera.distort(normalized + e * h) - camera.distort(normalized - e * h)) / (2.0 * h)
        };
        Matrix2::from_columns(&[column(Vector2::x()), column(Vector2::y())])
    } else {
        Matrix2::identity()
    };
    // d pixel / d x_cam, then through d x_cam / d(ω, v) = [−[x_cam]× | I].
    let a = Matrix2::new(fx, 0.0, 0.0, fy) * d_distorted * d_normalized;
    let mut jacobian = SMatrix::<f64, 2, 6>::zeros();
    jacobian
        .fixed_columns_mut::<3>(0)
        .copy_from(&(-a * p.cross_matrix()));
    jacobian.fixed_columns_mut::<3>(3).copy_from(&a);
    Some((residual, jacobian))
}

#[cfg(test)]
mod tests;
