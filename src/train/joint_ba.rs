//! GloSplat's joint bundle-adjustment loss on separate track points (SPEC §4):
//!
//! `L_BA = λ_BA · (1/N) · Σ_k Σ_(j,p)∈T_k ρ(‖π_j(X_k) − u_jp‖²)`,
//! `ρ(s) = s` for `s ≤ δ²`, `2δ√s − δ²` otherwise (Ceres' `HuberLoss(δ)` without its ½; SPEC §4
//! with δ = 1 px gives `ρ(s) = s`, `2√s − 1`), `π_j` the pinhole projection of image `j` after
//! `cam_from_world_j` (training images are undistorted to pinhole).
//!
//! The track points `X_k` are their own parameters, initialized from the SfM points and never
//! merged with the Gaussian centres (SPEC §4: merging lowers PSNR).
//!
//! # Normalization
//! SPEC §4 and the paper write a plain sum. The sum is `N` (number of observations) times the
//! mean, so the two differ only by a constant folded into λ_BA; [`BaNormalization::Mean`]
//! (default) divides by the fixed `N` of the problem, so λ_BA does not depend on how many tracks a
//! scene has. `N` counts every observation, also those skipped behind the camera, so one
//! observation crossing the near plane does not reweight all others.
//!
//! # Gradients
//! With `x = R X + t`, `r = π(x) − u`, `g_r = w ρ'(s) 2r` (`w` = λ_BA/N or λ_BA) and
//! `g_x = Jπᵀ g_r`: `∂L/∂X = Rᵀ g_x`; for the left perturbation `cam_from_world ← exp(ξ)·T`,
//! `δx = ρ + φ × x`, so `∂L/∂ρ = g_x`, `∂L/∂φ = x × g_x` — the renderer's pose-gradient
//! convention, so the two add.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix2x3, Vector2, Vector3};

use crate::camera::Camera;
use crate::ids::{CameraId, ImageId, Point3DId};
use crate::io::colmap_model::SparseModel;
use crate::splat::camera::Pinhole;

/// Bad input to the joint-BA loss.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum JointBaError {
    #[error(
        "camera {camera_id} is {model} with non-zero distortion; joint BA needs pinhole \
         intrinsics (undistort the images first)"
    )]
    NotPinhole { camera_id: CameraId, model: String },
    #[error("image {image_id} uses camera {camera_id}, which is not in the model")]
    MissingCamera {
        image_id: ImageId,
        camera_id: CameraId,
    },
    #[error("image {image_id} observes point {point_id}, which is not in the model")]
    MissingPoint {
        image_id: ImageId,
        point_id: Point3DId,
    },
    #[error(
        "observation {index} refers to image {image} and point {point}; the problem has \
         {num_images} images and {num_points} points"
    )]
    ObservationIndex {
        index: usize,
        image: usize,
        point: usize,
        num_images: usize,
        num_points: usize,
    },
    #[error("{what}: {got} entries, the problem has {expected}")]
    Length {
        what: &'static str,
        got: usize,
        expected: usize,
    },
}

/// How the per-observation terms are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaNormalization {
    /// `Σ ρ` (SPEC §4 as written).
    Sum,
    /// `Σ ρ / N` (module docs).
    Mean,
}

/// Options of the joint-BA loss.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JointBaOptions {
    /// Huber threshold δ on the pixel error, px: `ρ` is quadratic in the error up to δ and linear
    /// beyond (SPEC §4: δ = 1 px, Ceres `HuberLoss(1.0)`).
    pub huber_delta_px: f64,
    /// λ_BA, the weight of L_BA in `L = L_photo + λ_BA·L_BA`. SPEC §4: *choose*. Default 1.0 with
    /// the mean, from the magnitude of the pose gradients: for a rotation error `δφ` the mean
    /// Huber loss has pose gradient ≈ `2f²δφ / n_images` (≈ 1 at f = 1000 px, 200 images,
    /// 0.1 px), an L1 photometric loss ≈ `mean|∇I|·f` (≈ 10–50), so at λ_BA = 1 the BA term
    /// dominates pose updates for errors of a few pixels and the photometric term refines below
    /// a pixel, the division of labour the paper describes. Not yet measured on training runs.
    /// 0 gives SPEC §4's "no joint BA" ablation.
    pub weight: f64,
    pub normalization: BaNormalization,
    /// Observations whose camera-frame depth is not above this are skipped (and counted), scene
    /// units. Default 0: only points at or behind the camera centre. The renderer's 0.01
    /// (gsplat `near_plane`) presumes a world normalized to unit extent; COLMAP models come at
    /// any scale (fixtures/lund-mini has depths ≈ 1e-3), so pass the renderer's near once the
    /// world is normalized.
    pub near: f64,
}

impl Default for JointBaOptions {
    fn default() -> Self {
        Self {
            huber_delta_px: 1.0,
            weight: 1.0,
            normalization: BaNormalization::Mean,
            near: 0.0,
        }
    }
}

/// One observation: image `image` sees track point `point` at `pixel` (COLMAP pixel convention,
/// top-left pixel centre (0.5, 0.5), the renderer's convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    pub image: usize,
    pub point: usize,
    pub pixel: Vector2<f64>,
}

/// The fixed part of the joint-BA problem: intrinsics and observations, with the SfM values the
/// learnable poses and track points start from.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackObservations {
    /// Image `j`'s id (ascending, the model's image order).
    pub image_ids: Vec<ImageId>,
    /// Image `j`'s pinhole intrinsics.
    pub intrinsics: Vec<Pinhole>,
    /// Track point `k`'s id (ascending).
    pub point_ids: Vec<Point3DId>,
    pub observations: Vec<Observation>,
    /// SfM poses, one per image (the initial values of the learnable extrinsics).
    pub initial_cam_from_world: Vec<Isometry3<f64>>,
    /// SfM points, one per track (the initial values of the learnable track points).
    pub initial_points_world: Vec<Vector3<f64>>,
}

/// Pinhole intrinsics of a COLMAP camera whose model has no distortion or zero distortion.
pub fn pinhole_of(camera: &Camera) -> Result<Pinhole, JointBaError> {
    Pinhole::from_camera(camera).ok_or_else(|| JointBaError::NotPinhole {
        camera_id: camera.id,
        model: camera.model.name().to_string(),
    })
}

impl TrackObservations {
    /// The problem of a COLMAP sparse model: every registered image, every 3D point, every
    /// keypoint that observes a point (ordered by image, then keypoint).
    pub fn from_model(model: &SparseModel) -> Result<Self, JointBaError> {
        let point_ids: Vec<Point3DId> = model.points.keys().copied().collect();
        let point_index: HashMap<Point3DId, usize> = point_ids
            .iter()
            .enumerate()
            .map(|(k, id)| (*id, k))
            .collect();
        let mut out = TrackObservations {
            image_ids: Vec::with_capacity(model.images.len()),
            intrinsics: Vec::with_capacity(model.images.len()),
            initial_points_world: model.points.values().map(|p| p.xyz).collect(),
            point_ids,
            observations: Vec::with_capacity(model.num_observations()),
            initial_cam_from_world: Vec::with_capacity(model.images.len()),
        };
        for (j, image) in model.images.values().enumerate() {
            let camera =
                model
                    .cameras
                    .get(&image.camera_id)
                    .ok_or(JointBaError::MissingCamera {
                        image_id: image.id,
                        camera_id: image.camera_id,
                    })?;
            out.image_ids.push(image.id);
            out.intrinsics.push(pinhole_of(camera)?);
            out.initial_cam_from_world.push(image.cam_from_world);
            for p in &image.points2d {
                let Some(point_id) = p.point3d_id else {
                    continue;
                };
                let &point = point_index
                    .get(&point_id)
                    .ok_or(JointBaError::MissingPoint {
                        image_id: image.id,
                        point_id,
                    })?;
                out.observations.push(Observation {
                    image: j,
                    point,
                    pixel: p.xy,
                });
            }
        }
        Ok(out)
    }

    pub fn num_images(&self) -> usize {
        self.image_ids.len()
    }

    pub fn num_points(&self) -> usize {
        self.point_ids.len()
    }

    /// Index of an image id in this problem.
    pub fn image_index(&self, id: ImageId) -> Option<usize> {
        self.image_ids.binary_search(&id).ok()
    }

    fn check(
        &self,
        cam_from_world: &[Isometry3<f64>],
        points_world: &[Vector3<f64>],
    ) -> Result<(), JointBaError> {
        let check = |what, got, expected| {
            if got == expected {
                Ok(())
            } else {
                Err(JointBaError::Length {
                    what,
                    got,
                    expected,
                })
            }
        };
        check("poses", cam_from_world.len(), self.num_images())?;
        check("intrinsics", self.intrinsics.len(), self.num_images())?;
        check("track points", points_world.len(), self.num_points())?;
        if let Some((index, bad)) = self
            .observations
            .iter()
            .enumerate()
            .find(|(_, o)| o.image >= self.num_images() || o.point >= self.num_points())
        {
            return Err(JointBaError::ObservationIndex {
                index,
                image: bad.image,
                point: bad.point,
                num_images: self.num_images(),
                num_points: self.num_points(),
            });
        }
        Ok(())
    }

    /// Pixel reprojection error `‖π_j(X_k) − u‖` of each observation, `None` where the point is
    /// not in front of the camera (`z ≤ near`) or not finite.
    pub fn reprojection_errors(
        &self,
        cam_from_world: &[Isometry3<f64>],
        points_world: &[Vector3<f64>],
        near: f64,
    ) -> Result<Vec<Option<f64>>, JointBaError> {
        self.check(cam_from_world, points_world)?;
        Ok(self
            .observations
            .iter()
            .map(|o| {
                let x = cam_from_world[o.image] * nalgebra::Point3::from(points_world[o.point]);
                project(&x.coords, &self.intrinsics[o.image], near).map(|uv| (uv - o.pixel).norm())
            })
            .collect())
    }
}

/// `π(x)` for a camera-frame point in front of the camera.
fn project(x: &Vector3<f64>, k: &Pinhole, near: f64) -> Option<Vector2<f64>> {
    let in_front = x.z > near; // false for NaN too
    let uv = Vector2::new(k.fx * x.x / x.z + k.cx, k.fy * x.y / x.z + k.cy);
    (in_front && uv.iter().all(|v| v.is_finite())).then_some(uv)
}

/// Huber on the squared norm (module docs): `(ρ(s), ρ'(s))`.
pub fn huber_squared(s: f64, delta: f64) -> (f64, f64) {
    if s <= delta * delta {
        (s, 1.0)
    } else {
        let root = s.sqrt();
        (2.0 * delta * root - delta * delta, delta / root)
    }
}

/// The loss and its gradients.
#[derive(Clone, Debug, PartialEq)]
pub struct BaEvaluation {
    /// The weighted, normalized loss `λ_BA·L_BA` that enters the total loss.
    pub loss: f64,
    /// `Σ ρ` over the observations used (unweighted, unnormalized).
    pub huber_sum: f64,
    /// Observations that contributed.
    pub num_used: usize,
    /// Observations skipped because the point was not in front of the camera (`z ≤ near`, or
    /// the projection was not finite).
    pub num_behind: usize,
    /// `∂(λ_BA·L_BA)/∂ξ_j`, left-perturbation tangent `[ρ, φ]` per image.
    pub grad_cam_from_world: Vec<[f64; 6]>,
    /// `∂(λ_BA·L_BA)/∂X_k` per track point.
    pub grad_points_world: Vec<Vector3<f64>>,
}

/// Evaluates `λ_BA·L_BA` and its analytic gradients at the given poses and track points.
pub fn evaluate(
    problem: &TrackObservations,
    cam_from_world: &[Isometry3<f64>],
    points_world: &[Vector3<f64>],
    options: &JointBaOptions,
) -> Result<BaEvaluation, JointBaError> {
    problem.check(cam_from_world, points_world)?;
    let n = problem.observations.len();
    let w = match options.normalization {
        BaNormalization::Sum => options.weight,
        BaNormalization::Mean if n > 0 => options.weight / n as f64,
        BaNormalization::Mean => 0.0,
    };
    let rotations: Vec<_> = cam_from_world
        .iter()
        .map(|p| p.rotation.to_rotation_matrix().into_inner())
        .collect();
    let mut out = BaEvaluation {
        loss: 0.0,
        huber_sum: 0.0,
        num_used: 0,
        num_behind: 0,
        grad_cam_from_world: vec![[0.0; 6]; problem.num_images()],
        grad_points_world: vec![Vector3::zeros(); problem.num_points()],
    };
    for o in &problem.observations {
        let r_mat = &rotations[o.image];
        let x = r_mat * points_world[o.point] + cam_from_world[o.image].translation.vector;
        let k = &problem.intrinsics[o.image];
        let Some(uv) = project(&x, k, options.near) else {
            out.num_behind += 1;
            continue;
        };
        let r = uv - o.pixel;
        let (rho, drho) = huber_squared(r.norm_squared(), options.huber_delta_px);
        out.huber_sum += rho;
        out.num_used += 1;
        let g_r = r * (2.0 * w * drho);
        let jac = Matrix2x3::new(
            k.fx / x.z,
            0.0,
            -k.fx * x.x / (x.z * x.z),
            0.0,
            k.fy / x.z,
            -k.fy * x.y / (x.z * x.z),
        );
        let g_x = jac.transpose() * g_r;
        out.grad_points_world[o.point] += r_mat.transpose() * g_x;
        let g_phi = x.cross(&g_x);
        let g = &mut out.grad_cam_from_world[o.image];
        for c in 0..3 {
            g[c] += g_x[c];
            g[3 + c] += g_phi[c];
        }
    }
    out.loss = w * out.huber_sum;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::pose_update::se3_exp;

    fn pinhole(f: f64) -> Pinhole {
        Pinhole {
            fx: f,
            fy: 1.1 * f,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        }
    }

    /// Three cameras, seven points; residuals from sub-pixel (quadratic Huber branch) to tens of
    /// pixels (linear branch), and one point behind camera 2.
    fn problem() -> (TrackObservations, Vec<Isometry3<f64>>, Vec<Vector3<f64>>) {
        let poses = vec![
            Isometry3::new(Vector3::new(0.1, -0.2, 4.0), Vector3::new(0.05, 0.1, -0.02)),
            Isometry3::new(Vector3::new(-0.5, 0.1, 4.5), Vector3::new(-0.1, 0.3, 0.05)),
            Isometry3::new(Vector3::new(0.3, 0.3, 1.0), Vector3::new(0.0, 0.0, 0.1)),
        ];
        let mut points: Vec<Vector3<f64>> = (0..6)
            .map(|k| {
                let t = k as f64;
                Vector3::new(0.4 * t - 1.0, 0.3 * (t * 1.7).sin(), 0.5 * (t * 0.9).cos())
            })
            .collect();
        // In front of cameras 0 and 1 (z ≈ 1), behind camera 2 (z ≈ −2).
        points.push(Vector3::new(0.1, 0.2, -3.0));
        let mut observations = Vec::new();
        let mut behind = 0;
        for (j, pose) in poses.iter().enumerate() {
            let k = pinhole(500.0 + 20.0 * j as f64);
            for (p, x) in points.iter().enumerate() {
                let xc = pose * nalgebra::Point3::from(*x);
                let uv = if xc.z > 0.01 {
                    Vector2::new(k.fx * xc.x / xc.z + k.cx, k.fy * xc.y / xc.z + k.cy)
                } else {
                    behind += 1;
                    Vector2::new(100.0, 100.0)
                };
                let noise = 0.3 * ((j * 7 + p * 3) as f64).sin() * (1.0 + 15.0 * (p % 2) as f64);
                observations.push(Observation {
                    image: j,
                    point: p,
                    pixel: uv + Vector2::new(noise, -0.7 * noise),
                });
            }
        }
        assert!(behind >= 1, "the fixture must have a point behind a camera");
        let problem = TrackObservations {
            image_ids: (1..=3).map(ImageId).collect(),
            intrinsics: (0..3).map(|j| pinhole(500.0 + 20.0 * j as f64)).collect(),
            point_ids: (1..=7).map(Point3DId).collect(),
            observations,
            initial_cam_from_world: poses.clone(),
            initial_points_world: points.clone(),
        };
        (problem, poses, points)
    }

    #[test]
    fn huber_matches_ceres_form() {
        assert_eq!(huber_squared(0.25, 1.0), (0.25, 1.0));
        let (rho, d) = huber_squared(9.0, 1.0);
        assert!((rho - 5.0).abs() < 1e-15 && (d - 1.0 / 3.0).abs() < 1e-15);
        // δ = 2: ρ(s) = 4√s − 4 beyond s = 4; continuous and C¹ at the kink.
        let (below, d_below) = huber_squared(4.0, 2.0);
        let (above, d_above) = huber_squared(4.0 + 1e-9, 2.0);
        assert!((below - above).abs() < 1e-8 && (d_below - d_above).abs() < 1e-9);
    }

    #[test]
    fn gradients_match_finite_differences() {
        let (problem, poses, points) = problem();
        let options = JointBaOptions {
            weight: 0.7,
            ..Default::default()
        };
        let eval = evaluate(&problem, &poses, &points, &options).unwrap();
        assert!(eval.num_behind >= 1);
        assert_eq!(eval.num_used + eval.num_behind, problem.observations.len());
        let n = problem.observations.len() as f64;
        assert!((eval.loss - 0.7 * eval.huber_sum / n).abs() < 1e-12);
        // Both Huber branches are exercised.
        let errors = problem.reprojection_errors(&poses, &points, 0.01).unwrap();
        assert!(errors.iter().flatten().any(|e| *e < 1.0));
        assert!(errors.iter().flatten().any(|e| *e > 5.0));

        let loss = |poses: &[Isometry3<f64>], points: &[Vector3<f64>]| {
            evaluate(&problem, poses, points, &options).unwrap().loss
        };
        let h = 1e-6;
        for (k, grad) in eval.grad_points_world.iter().enumerate() {
            for c in 0..3 {
                let mut plus = points.clone();
                let mut minus = points.clone();
                plus[k][c] += h;
                minus[k][c] -= h;
                let fd = (loss(&poses, &plus) - loss(&poses, &minus)) / (2.0 * h);
                assert!(
                    (fd - grad[c]).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "point {k}[{c}]: fd {fd} vs {}",
                    grad[c]
                );
            }
        }
        for (j, grad) in eval.grad_cam_from_world.iter().enumerate() {
            for c in 0..6 {
                let mut xi = [0.0; 6];
                xi[c] = h;
                let mut plus = poses.clone();
                plus[j] = se3_exp(&xi) * poses[j];
                xi[c] = -h;
                let mut minus = poses.clone();
                minus[j] = se3_exp(&xi) * poses[j];
                let fd = (loss(&plus, &points) - loss(&minus, &points)) / (2.0 * h);
                assert!(
                    (fd - grad[c]).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "pose {j}[{c}]: fd {fd} vs {}",
                    grad[c]
                );
            }
        }
        // Some gradient is non-trivial (the test is not passing on zeros).
        assert!(eval
            .grad_cam_from_world
            .iter()
            .flatten()
            .any(|g| g.abs() > 1.0));
    }

    /// The pose gradient is the renderer's: feeding `∂L/∂R = g_x Xᵀ`, `∂L/∂t = g_x` to
    /// `PoseGradAccum::to_tangent` gives the same tangent, so BA and photometric gradients add.
    #[test]
    fn pose_gradient_uses_the_renderer_convention() {
        let (mut problem, poses, points) = problem();
        problem
            .observations
            .retain(|o| o.image == 1 && o.point == 3);
        assert_eq!(problem.observations.len(), 1);
        let options = JointBaOptions::default();
        let eval = evaluate(&problem, &poses, &points, &options).unwrap();
        let o = problem.observations[0];
        let pose = poses[o.image];
        let x = pose * nalgebra::Point3::from(points[o.point]);
        let k = &problem.intrinsics[o.image];
        let r = Vector2::new(k.fx * x.x / x.z + k.cx, k.fy * x.y / x.z + k.cy) - o.pixel;
        let (_, drho) = huber_squared(r.norm_squared(), options.huber_delta_px);
        let g_r = r * (2.0 * drho);
        let jac = Matrix2x3::new(
            k.fx / x.z,
            0.0,
            -k.fx * x.x / (x.z * x.z),
            0.0,
            k.fy / x.z,
            -k.fy * x.y / (x.z * x.z),
        );
        let g_x = jac.transpose() * g_r;
        let accum = crate::splat::reference::project::PoseGradAccum {
            rotation: g_x * points[o.point].transpose(),
            translation: g_x,
        };
        let renderer = accum.to_tangent(&pose);
        for (c, (ours, theirs)) in eval.grad_cam_from_world[o.image]
            .iter()
            .zip(renderer)
            .enumerate()
        {
            assert!(
                (ours - theirs).abs() <= 1e-9 * (1.0 + ours.abs()),
                "{c}: {ours} vs {theirs}"
            );
        }
    }

    #[test]
    fn sum_normalization_is_n_times_the_mean() {
        let (problem, poses, points) = problem();
        let mean = evaluate(&problem, &poses, &points, &JointBaOptions::default()).unwrap();
        let sum_options = JointBaOptions {
            normalization: BaNormalization::Sum,
            ..Default::default()
        };
        let sum = evaluate(&problem, &poses, &points, &sum_options).unwrap();
        let n = problem.observations.len() as f64;
        assert!((sum.loss - n * mean.loss).abs() < 1e-9 * sum.loss);
        assert!((sum.grad_points_world[2] - mean.grad_points_world[2] * n).norm() < 1e-9);
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let (problem, poses, points) = problem();
        let err = evaluate(&problem, &poses[..2], &points, &JointBaOptions::default());
        assert!(matches!(
            err,
            Err(JointBaError::Length { what: "poses", .. })
        ));
        let mut broken = problem.clone();
        broken.observations[4].point = 99;
        let err = evaluate(&broken, &poses, &points, &JointBaOptions::default());
        assert!(matches!(
            err,
            Err(JointBaError::ObservationIndex {
                index: 4,
                point: 99,
                ..
            })
        ));
    }

    /// The real COLMAP model of fixtures/lund-mini: our reprojection errors reproduce COLMAP's
    /// stored per-point errors, and the non-pinhole camera is refused.
    #[test]
    fn from_model_reproduces_colmap_reprojection_errors() {
        let dir =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/sparse/0");
        let mut model = crate::io::colmap_model::read_model(&dir).unwrap();
        let err = TrackObservations::from_model(&model).unwrap_err();
        assert!(matches!(err, JointBaError::NotPinhole { .. }), "{err}");
        // SIMPLE_RADIAL with k ≈ −8.8e-5: inside the 512×384 image, dropping k moves a
        // projection by < 0.02 px (k·r³·f with r ≤ 0.83).
        for camera in model.cameras.values_mut() {
            assert_eq!(camera.model, crate::camera::CameraModel::SimpleRadial);
            assert!(camera.params[3].abs() < 1e-4);
            camera.params[3] = 0.0;
        }
        let problem = TrackObservations::from_model(&model).unwrap();
        assert_eq!(problem.num_images(), model.images.len());
        assert_eq!(problem.num_points(), model.points.len());
        assert_eq!(problem.observations.len(), model.num_observations());
        let errors = problem
            .reprojection_errors(
                &problem.initial_cam_from_world,
                &problem.initial_points_world,
                JointBaOptions::default().near,
            )
            .unwrap();
        assert!(errors.iter().all(Option::is_some));
        // COLMAP's point error is the mean over its track; compare per point. A point seen
        // outside the image in the pinhole model is one that COLMAP explains through the
        // distortion polynomial folding over far from the centre (lund-mini has one: depth 0.05
        // in image 7, normalized radius ≈ 107, where 1 + k·r² ≈ 0); those are left out.
        let mut per_point = vec![(0.0, 0usize, true); problem.num_points()];
        for (o, e) in problem.observations.iter().zip(&errors) {
            let k = &problem.intrinsics[o.image];
            let x = problem.initial_cam_from_world[o.image]
                * nalgebra::Point3::from(problem.initial_points_world[o.point]);
            let (u, v) = (k.fx * x.x / x.z + k.cx, k.fy * x.y / x.z + k.cy);
            let inside = (0.0..k.width as f64).contains(&u) && (0.0..k.height as f64).contains(&v);
            let entry = &mut per_point[o.point];
            entry.0 += e.unwrap_or(f64::NAN);
            entry.1 += 1;
            entry.2 &= inside;
        }
        let mut worst: f64 = 0.0;
        let mut outside = 0;
        for (k, point) in model.points.values().enumerate() {
            let (sum, count, inside) = per_point[k];
            if !inside {
                outside += 1;
                continue;
            }
            worst = worst.max((sum / count as f64 - point.error).abs());
        }
        eprintln!(
            "lund-mini: largest per-point error difference to COLMAP {worst:.2e} px, {outside} \
             point(s) outside the image"
        );
        assert!(outside <= 1, "{outside} points project outside the image");
        assert!(worst < 0.01, "largest per-point difference {worst} px");
        let eval = evaluate(
            &problem,
            &problem.initial_cam_from_world,
            &problem.initial_points_world,
            &JointBaOptions::default(),
        )
        .unwrap();
        assert_eq!(eval.num_behind, 0);
        let expected: f64 = errors
            .iter()
            .map(|e| huber_squared(e.unwrap_or(f64::NAN).powi(2), 1.0).0)
            .sum::<f64>()
            / errors.len() as f64;
        assert!(
            (eval.loss - expected).abs() < 1e-9 * expected,
            "{} vs {expected}",
            eval.loss
        );
    }
}
