//! Camera-pose updates on SE(3) and the small CPU Adam that drives them (SPEC §4: "camera
//! extrinsics (SE(3), updated by composition with exp(ξ))"; GloSplat does this through PyPose).
//!
//! # Convention
//! The tangent `ξ = [ρ, φ]` (translation, rotation) is that of the renderer's pose gradient
//! (`splat::reference`): a LEFT perturbation `cam_from_world ← exp(ξ)·cam_from_world`, so the
//! photometric gradient and the BA gradient ([`super::joint_ba`]) add coordinate by coordinate.
//! One Adam step computes the per-coordinate direction `d = m̂ / (√v̂ + ε)` and applies
//! `cam_from_world ← exp(−lr·d)·cam_from_world` with the exact SE(3) exponential [`se3_exp`].
//!
//! nalgebra's `Isometry3::new(translation, axis_angle)` is NOT that exponential: it takes the
//! translation as is, where `exp(ξ)` has translation `V(φ)·ρ`. The two agree to first order in
//! `φ`; here the exact `V` is used so that a step is a true group exponential.
//!
//! The Adam moments are kept in the tangent at the current pose and are not transported when the
//! pose moves (the per-step change of frame is a rotation by `lr·|d| ≲ lr` radians); PyPose and
//! gsplat's pose module do the same.
//!
//! # Gauge
//! SPEC §2.5 fixes the first pose and nothing else, and SPEC §4 says nothing more, so the first
//! pose is frozen (never touched: it stays bit-identical) and the scale is left free. L_BA alone is
//! scale-invariant (its gradient has no component along the global scale), and in joint training
//! the Gaussians pin the scale through the photometric loss.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// Bad input to a pose or point update.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PoseUpdateError {
    #[error("{what}: {got} entries, the optimizer holds {expected}")]
    Length {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("the gradient of entry {index} is not finite")]
    NonFinite { index: usize },
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The left Jacobian of SO(3), `V(φ) = I + (1−cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×²`, with
/// Taylor coefficients below θ = 1e-4 (where the closed form loses digits to cancellation).
pub fn so3_left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let (a, b) = if theta < 1e-4 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    let k = skew(phi);
    Matrix3::identity() + k * a + k * k * b
}

/// The exact SE(3) exponential of `ξ = [ρ, φ]`: rotation `exp([φ]×)`, translation `V(φ)·ρ`.
pub fn se3_exp(xi: &[f64; 6]) -> Isometry3<f64> {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    let translation = so3_left_jacobian(&phi) * rho;
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// The SE(3) logarithm, inverse of [`se3_exp`] for rotation angles below π.
pub fn se3_log(pose: &Isometry3<f64>) -> [f64; 6] {
    let phi = pose.rotation.scaled_axis();
    let v = so3_left_jacobian(&phi);
    let rho = v
        .try_inverse()
        .map_or(pose.translation.vector, |inv| inv * pose.translation.vector);
    [rho.x, rho.y, rho.z, phi.x, phi.y, phi.z]
}

/// Adam hyper-parameters shared by [`VecAdam`] users.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamParams {
    /// First-moment decay (Adam paper / PyTorch default 0.9).
    pub beta1: f64,
    /// Second-moment decay (Adam paper / PyTorch default 0.999).
    pub beta2: f64,
    /// Added to `√v̂` (PyTorch default 1e-8, which gsplat's pose optimizer uses).
    pub eps: f64,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Adam over `len` small fixed-size vectors (6 for poses, 3 for track points), f64, CPU.
/// One shared step counter (all entries step together), bias-corrected as in the Adam paper.
#[derive(Clone, Debug, PartialEq)]
pub struct VecAdam<const N: usize> {
    pub params: AdamParams,
    /// Number of steps taken.
    pub step: u64,
    /// First moments.
    pub m: Vec<[f64; N]>,
    /// Second moments.
    pub v: Vec<[f64; N]>,
}

impl<const N: usize> VecAdam<N> {
    pub fn new(len: usize, params: AdamParams) -> Self {
        Self {
            params,
            step: 0,
            m: vec![[0.0; N]; len],
            v: vec![[0.0; N]; len],
        }
    }

    pub fn len(&self) -> usize {
        self.m.len()
    }

    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// Advances the step counter; call once per optimizer step before [`Self::direction`].
    pub fn begin_step(&mut self) {
        self.step += 1;
    }

    /// Updates entry `i`'s moments with `grad` and returns the Adam direction `m̂ / (√v̂ + ε)`
    /// (the caller multiplies by `−lr`).
    pub fn direction(&mut self, i: usize, grad: &[f64; N]) -> [f64; N] {
        let AdamParams { beta1, beta2, eps } = self.params;
        let t = self.step.max(1) as i32;
        let bias1 = 1.0 - beta1.powi(t);
        let bias2 = 1.0 - beta2.powi(t);
        let (m, v) = (&mut self.m[i], &mut self.v[i]);
        let mut d = [0.0; N];
        for c in 0..N {
            m[c] = beta1 * m[c] + (1.0 - beta1) * grad[c];
            v[c] = beta2 * v[c] + (1.0 - beta2) * grad[c] * grad[c];
            d[c] = (m[c] / bias1) / ((v[c] / bias2).sqrt() + eps);
        }
        d
    }

    /// Zeroes entry `i`'s moments.
    pub fn reset(&mut self, i: usize) {
        self.m[i] = [0.0; N];
        self.v[i] = [0.0; N];
    }

    fn check_len(&self, what: &'static str, got: usize) -> Result<(), PoseUpdateError> {
        if got != self.len() {
            return Err(PoseUpdateError::Length {
                what,
                got,
                expected: self.len(),
            });
        }
        Ok(())
    }
}

/// Options of the pose optimizer.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseAdamOptions {
    /// Learning rate of the translation part `ρ`, scene units per step. SPEC §4 leaves the
    /// extrinsics rate *choose*; default gsplat's pose-module rate 1e-5 (times the scene extent
    /// if the caller wants it scale-aware).
    pub lr_translation: f64,
    /// Learning rate of the rotation part `φ`, radians per step (gsplat's 1e-5 likewise).
    pub lr_rotation: f64,
    /// Both rates decay exponentially from `lr_*` at step 0 to `lr_final_fraction · lr_*` at
    /// step [`Self::lr_decay_steps`] and stay there ([`Self::lr_scale_at`]). Default 0.01: the
    /// ratio of 3DGS's means schedule (1.6e-4 → 1.6e-6), and gsplat decays its pose optimizer by
    /// 0.01 over the run too (`ExponentialLR(gamma = 0.01^(1/max_steps))`). Adam's steps are
    /// ≈ `lr` in size whatever the gradient's, so late in a long run a constant rate keeps the
    /// poses jittering by ≈ `lr` per step; the decay lets them settle. In a short run it only
    /// slows the travel (issue-6 test, 40 steps from 3e-3: 0.43° → 1.13° mean rotation error with
    /// a decay to 1%), so short runs pass 1 (no decay).
    pub lr_final_fraction: f64,
    /// Steps over which the rates decay. Default 30 000 (3DGS `position_lr_max_steps`, the means'
    /// schedule). A constant rather than the run's step count, so that a run resumed to more
    /// steps (`--resume` with a larger `--steps`) follows the same schedule as a straight one.
    pub lr_decay_steps: u32,
    /// Poses stay where they are up to and including this (1-based) step; from the next step on
    /// they follow their gradients. Default 0 (from the first step, gsplat's pose module).
    /// Early photometric pose gradients come from Gaussians that are still blobs, and pull
    /// poses towards whatever explains the blobs (BARF's coarse-to-fine and CF-3DGS's staged
    /// optimization start the poses late for the same reason). On nerf-chair after the bundle
    /// adjustment before training, starting at step 300 changed nothing measurable (README).
    pub start_step: u32,
    pub adam: AdamParams,
    /// `--freeze-poses`: no pose is ever updated (the SPEC §4 ablation "poses frozen after SfM").
    pub freeze_all: bool,
    /// Freeze pose 0 to fix the gauge (SPEC §2.5 "first pose fixed"). Default true.
    pub freeze_first: bool,
}

impl Default for PoseAdamOptions {
    fn default() -> Self {
        Self {
            lr_translation: 1e-5,
            lr_rotation: 1e-5,
            lr_final_fraction: 0.01,
            lr_decay_steps: 30_000,
            start_step: 0,
            adam: AdamParams::default(),
            freeze_all: false,
            freeze_first: true,
        }
    }
}

impl PoseAdamOptions {
    /// The factor on both rates at (1-based) step `step`: `lr_final_fraction^s`,
    /// `s = clamp(step / lr_decay_steps, 0, 1)` (the shape of [`super::adam::ExponentialSchedule`]).
    pub fn lr_scale_at(&self, step: u32) -> f64 {
        if self.lr_final_fraction <= 0.0 || self.lr_decay_steps == 0 {
            // No log-interpolation towards 0 (as `ExponentialSchedule`): the final value at once.
            return self.lr_final_fraction.max(0.0);
        }
        let s = (f64::from(step) / f64::from(self.lr_decay_steps)).clamp(0.0, 1.0);
        self.lr_final_fraction.powf(s)
    }
}

/// Per-pose Adam on the 6-vector left tangent, applied by composition (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseAdam {
    pub options: PoseAdamOptions,
    pub adam: VecAdam<6>,
    /// Poses that are never updated (pose 0 with `freeze_first`, all with `freeze_all`, and any
    /// the caller adds, e.g. held-out views under [`super::split::HeldOutPoses::Frozen`]).
    pub frozen: Vec<bool>,
}

impl PoseAdam {
    pub fn new(num_poses: usize, options: PoseAdamOptions) -> Self {
        let mut frozen = vec![options.freeze_all; num_poses];
        if options.freeze_first {
            if let Some(first) = frozen.first_mut() {
                *first = true;
            }
        }
        Self {
            adam: VecAdam::new(num_poses, options.adam),
            options,
            frozen,
        }
    }

    /// Also freezes every pose whose flag is set in `mask` (e.g.
    /// [`super::split::Split::frozen_poses`]); existing freezes stay.
    pub fn freeze(&mut self, mask: &[bool]) -> Result<(), PoseUpdateError> {
        self.adam.check_len("freeze mask", mask.len())?;
        for (frozen, &m) in self.frozen.iter_mut().zip(mask) {
            *frozen |= m;
        }
        Ok(())
    }

    /// One Adam step: `cam_from_world[j] ← exp(−lr·d_j)·cam_from_world[j]` for every pose that is
    /// not frozen, `lr = lr_scale · (lr_translation, lr_rotation)` (the caller's schedule).
    /// Frozen poses and their moments are not touched.
    pub fn step(
        &mut self,
        cam_from_world: &mut [Isometry3<f64>],
        grads: &[[f64; 6]],
        lr_scale: f64,
    ) -> Result<(), PoseUpdateError> {
        self.adam.check_len("poses", cam_from_world.len())?;
        self.adam.check_len("pose gradients", grads.len())?;
        if let Some(index) = grads.iter().position(|g| !g.iter().all(|v| v.is_finite())) {
            return Err(PoseUpdateError::NonFinite { index });
        }
        self.adam.begin_step();
        let lr_t = lr_scale * self.options.lr_translation;
        let lr_r = lr_scale * self.options.lr_rotation;
        for (j, (pose, grad)) in cam_from_world.iter_mut().zip(grads).enumerate() {
            if self.frozen[j] {
                continue;
            }
            let d = self.adam.direction(j, grad);
            let xi = [
                -lr_t * d[0],
                -lr_t * d[1],
                -lr_t * d[2],
                -lr_r * d[3],
                -lr_r * d[4],
                -lr_r * d[5],
            ];
            *pose = se3_exp(&xi) * *pose;
        }
        Ok(())
    }
}

/// Plain Adam on 3D points (the track points `X_k` of [`super::joint_ba`]):
/// `X ← X − lr·m̂/(√v̂+ε)`.
#[derive(Clone, Debug, PartialEq)]
pub struct PointAdam {
    /// Scene units per step. SPEC gives no rate for track points; the natural choice is the
    /// Gaussian-mean rate (SPEC §4: 1.6e-4 × scene extent), which the caller passes in.
    pub lr: f64,
    pub adam: VecAdam<3>,
}

impl PointAdam {
    pub fn new(num_points: usize, lr: f64, params: AdamParams) -> Self {
        Self {
            lr,
            adam: VecAdam::new(num_points, params),
        }
    }

    /// One step with learning rate `lr_scale · lr`.
    pub fn step(
        &mut self,
        points_world: &mut [Vector3<f64>],
        grads: &[Vector3<f64>],
        lr_scale: f64,
    ) -> Result<(), PoseUpdateError> {
        self.adam.check_len("points", points_world.len())?;
        self.adam.check_len("point gradients", grads.len())?;
        if let Some(index) = grads.iter().position(|g| !g.iter().all(|v| v.is_finite())) {
            return Err(PoseUpdateError::NonFinite { index });
        }
        self.adam.begin_step();
        let lr = lr_scale * self.lr;
        for (k, (x, g)) in points_world.iter_mut().zip(grads).enumerate() {
            let d = self.adam.direction(k, &[g.x, g.y, g.z]);
            *x -= Vector3::new(d[0], d[1], d[2]) * lr;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::{ImageId, Point3DId};
    use crate::splat::camera::Pinhole;
    use crate::train::joint_ba::{evaluate, JointBaOptions, Observation, TrackObservations};

    #[test]
    fn se3_exp_matches_the_matrix_exponential_and_log_inverts_it() {
        let xi = [0.3, -0.2, 0.5, 0.4, -0.7, 0.2];
        // exp of the 4×4 twist matrix by a long Taylor series.
        let mut twist = nalgebra::Matrix4::zeros();
        let phi = Vector3::new(xi[3], xi[4], xi[5]);
        twist.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&phi));
        twist[(0, 3)] = xi[0];
        twist[(1, 3)] = xi[1];
        twist[(2, 3)] = xi[2];
        let mut term = nalgebra::Matrix4::identity();
        let mut sum = nalgebra::Matrix4::identity();
        for k in 1..40 {
            term = term * twist / k as f64;
            sum += term;
        }
        let exp = se3_exp(&xi).to_homogeneous();
        assert!((exp - sum).abs().max() < 1e-14, "{exp} vs {sum}");
        // nalgebra's Isometry3::new is not the exponential (translation not multiplied by V).
        let naive = Isometry3::new(Vector3::new(xi[0], xi[1], xi[2]), phi).to_homogeneous();
        assert!((naive - sum).abs().max() > 1e-2);
        let back = se3_log(&se3_exp(&xi));
        for (a, b) in back.iter().zip(&xi) {
            assert!((a - b).abs() < 1e-13);
        }
        // Small angles use the Taylor branch; it must agree with the closed form at the seam.
        let tiny = Vector3::new(1e-4, 0.0, 0.0);
        let just_above = Vector3::new(1.0001e-4, 0.0, 0.0);
        assert!(
            (so3_left_jacobian(&tiny) - so3_left_jacobian(&just_above))
                .abs()
                .max()
                < 1e-8
        );
    }

    #[test]
    fn frozen_poses_are_not_touched_and_steps_follow_the_gradient() {
        let poses0 = vec![
            Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.01, 0.02, 0.03)),
            Isometry3::new(Vector3::new(-0.1, 0.0, 1.0), Vector3::new(0.0, 0.5, 0.0)),
        ];
        let grads = [[1.0, -2.0, 0.5, 0.1, 0.0, -0.3]; 2];
        let mut poses = poses0.clone();
        let mut opt = PoseAdam::new(2, PoseAdamOptions::default());
        opt.step(&mut poses, &grads, 1.0).unwrap();
        assert_eq!(poses[0], poses0[0]);
        // First Adam step: d = sign(g) (up to ε), so ξ = −lr·sign(g).
        let delta = se3_log(&(poses[1] * poses0[1].inverse()));
        let sign = [-1.0, 1.0, -1.0, -1.0, 0.0, 1.0];
        for c in 0..6 {
            assert!((delta[c] - 1e-5 * sign[c]).abs() < 1e-11, "{delta:?}");
        }
        let mut frozen = poses0.clone();
        let mut opt = PoseAdam::new(
            2,
            PoseAdamOptions {
                freeze_all: true,
                ..Default::default()
            },
        );
        opt.step(&mut frozen, &grads, 1.0).unwrap();
        assert_eq!(frozen, poses0);
        let mut opt = PoseAdam::new(2, PoseAdamOptions::default());
        opt.freeze(&[false, true]).unwrap();
        assert_eq!(opt.frozen, [true, true]);
        let mut held = poses0.clone();
        opt.step(&mut held, &grads, 1.0).unwrap();
        assert_eq!(held, poses0);
        assert!(matches!(
            opt.step(&mut frozen, &grads[..1], 1.0),
            Err(PoseUpdateError::Length { .. })
        ));
    }

    #[test]
    fn learning_rate_decays_exponentially_then_holds() {
        let options = PoseAdamOptions {
            lr_decay_steps: 100,
            ..Default::default()
        };
        assert_eq!(options.lr_scale_at(0), 1.0);
        assert!((options.lr_scale_at(50) - 0.1).abs() < 1e-12);
        assert!((options.lr_scale_at(100) - 0.01).abs() < 1e-15);
        assert!((options.lr_scale_at(1000) - 0.01).abs() < 1e-15);
        let constant = PoseAdamOptions {
            lr_final_fraction: 1.0,
            ..Default::default()
        };
        assert_eq!(constant.lr_scale_at(12_345), 1.0);
        // The scale reaches the step: 10 steps at scale 0.1 move a pose 10× less far.
        let grads = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]; 2];
        let angle_after = |scale: f64| {
            let mut poses = vec![Isometry3::identity(); 2];
            let mut opt = PoseAdam::new(2, PoseAdamOptions::default());
            for _ in 0..10 {
                opt.step(&mut poses, &grads, scale).unwrap();
            }
            poses[1].rotation.angle()
        };
        assert!((angle_after(1.0) - 10.0 * angle_after(0.1)).abs() < 1e-12);
    }

    /// Camera on a circle of radius 4 around the origin, looking at it (OpenCV axes).
    fn look_at(centre: Vector3<f64>) -> Isometry3<f64> {
        let z = (-centre).normalize();
        let x = Vector3::new(0.0, 0.0, 1.0).cross(&z).normalize();
        let y = z.cross(&x);
        let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            x.transpose(),
            y.transpose(),
            z.transpose(),
        ]));
        let rotation = UnitQuaternion::from_rotation_matrix(&r);
        Isometry3::from_parts(Translation3::from(-(rotation * centre)), rotation)
    }

    fn random_unit(rng: &mut impl rand::Rng) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }

    /// Points in [−1, 1]³ (the scene size).
    const SCENE_SIZE: f64 = 2.0;

    /// 20 random points seen by 5 cameras on an arc, every observation exact: the true model
    /// and its BA problem (started from the truth; the test perturbs it).
    fn ba_scene(
        rng: &mut impl rand::Rng,
    ) -> (Vec<Vector3<f64>>, Vec<Isometry3<f64>>, TrackObservations) {
        let points_true: Vec<Vector3<f64>> = (0..20)
            .map(|_| {
                Vector3::new(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                )
            })
            .collect();
        let poses_true: Vec<Isometry3<f64>> = (0..5)
            .map(|j| {
                let a = 0.4 * j as f64;
                look_at(Vector3::new(4.0 * a.cos(), 4.0 * a.sin(), 0.5))
            })
            .collect();
        let k = Pinhole {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
        };
        let mut observations = Vec::new();
        for (j, pose) in poses_true.iter().enumerate() {
            for (p, x) in points_true.iter().enumerate() {
                let xc = pose * nalgebra::Point3::from(*x);
                observations.push(Observation {
                    image: j,
                    point: p,
                    pixel: nalgebra::Vector2::new(
                        k.fx * xc.x / xc.z + k.cx,
                        k.fy * xc.y / xc.z + k.cy,
                    ),
                });
            }
        }
        let problem = TrackObservations {
            image_ids: (1..=5).map(ImageId).collect(),
            intrinsics: vec![k; 5],
            point_ids: (1..=20).map(Point3DId).collect(),
            observations,
            initial_cam_from_world: poses_true.clone(),
            initial_points_world: points_true.clone(),
        };
        (points_true, poses_true, problem)
    }

    /// Every pose but the first (the gauge) turned by 1–2° and moved by 2% of the scene size,
    /// every point moved by 2%.
    fn perturb(
        rng: &mut impl rand::Rng,
        poses_true: &[Isometry3<f64>],
        points_true: &[Vector3<f64>],
    ) -> (Vec<Isometry3<f64>>, Vec<Vector3<f64>>) {
        let mut poses = poses_true.to_vec();
        for pose in poses.iter_mut().skip(1) {
            let angle = rng.gen_range(1.0f64..2.0).to_radians();
            let rotation = UnitQuaternion::from_scaled_axis(random_unit(rng) * angle);
            let centre =
                crate::geometry::pose::centre(pose).coords + random_unit(rng) * (0.02 * SCENE_SIZE);
            let new_rotation = rotation * pose.rotation;
            *pose = crate::geometry::pose::pose_from_rotation_centre(
                new_rotation,
                &nalgebra::Point3::from(centre),
            );
        }
        let points: Vec<Vector3<f64>> = points_true
            .iter()
            .map(|x| x + random_unit(rng) * (0.02 * SCENE_SIZE))
            .collect();
        (poses, points)
    }

    /// 3000 steps of pose Adam and point Adam on L_BA alone; `(initial, final)` loss.
    fn descend_ba(
        problem: &TrackObservations,
        poses: &mut [Isometry3<f64>],
        points: &mut [Vector3<f64>],
    ) -> (f64, f64) {
        let options = PoseAdamOptions {
            lr_translation: 2e-3 * SCENE_SIZE,
            lr_rotation: 2e-3,
            ..Default::default()
        };
        let mut pose_adam = PoseAdam::new(5, options);
        let mut point_adam = PointAdam::new(20, 2e-3 * SCENE_SIZE, AdamParams::default());
        let ba = JointBaOptions::default();
        let steps = 3000;
        let initial_loss = evaluate(problem, poses, points, &ba).unwrap().loss;
        for step in 0..steps {
            // Exponential decay to 1% (the 3DGS mean-rate schedule's shape).
            let lr_scale = 0.01f64.powf(step as f64 / steps as f64);
            let eval = evaluate(problem, poses, points, &ba).unwrap();
            pose_adam
                .step(poses, &eval.grad_cam_from_world, lr_scale)
                .unwrap();
            point_adam
                .step(points, &eval.grad_points_world, lr_scale)
                .unwrap();
        }
        let final_loss = evaluate(problem, poses, points, &ba).unwrap().loss;
        (initial_loss, final_loss)
    }

    /// The largest `error` over the pairs of `a` and `b`.
    fn max_error<A, B>(a: &[A], b: &[B], error: impl Fn(&A, &B) -> f64) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| error(x, y))
            .fold(0.0, f64::max)
    }

    /// SPEC §4: gradient steps on L_BA alone (pose Adam + point Adam) recover perturbed poses.
    #[test]
    fn adam_on_ba_alone_recovers_perturbed_poses_and_points() {
        use crate::geometry::pose::centre;
        use rand::SeedableRng;

        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (points_true, poses_true, problem) = ba_scene(&mut rng);
        let (mut poses, mut points) = perturb(&mut rng, &poses_true, &points_true);
        let first = poses[0];
        let (initial_loss, final_loss) = descend_ba(&problem, &mut poses, &mut points);

        // The first pose is never touched.
        assert_eq!(poses[0].to_homogeneous(), first.to_homogeneous());
        assert_eq!(poses[0].rotation.coords, first.rotation.coords);
        // Rotations are gauge-free once the first pose is fixed.
        let max_rot_deg = max_error(&poses, &poses_true, |p, t| {
            (p.rotation * t.rotation.inverse()).angle().to_degrees()
        });
        // The remaining gauge is a scale about the first camera centre (SPEC fixes only the first
        // pose): fit it, then compare points and centres.
        let c0 = centre(&first).coords;
        let (num, den) = points
            .iter()
            .zip(&points_true)
            .fold((0.0, 0.0), |(n, d), (x, xt)| {
                (n + (x - c0).dot(&(xt - c0)), d + (xt - c0).norm_squared())
            });
        let scale = num / den;
        let max_point_err = max_error(&points, &points_true, |x, xt| {
            (x - (c0 + (xt - c0) * scale)).norm()
        });
        let max_centre_err = max_error(&poses, &poses_true, |p, t| {
            let (c, ct) = (centre(p).coords, centre(t).coords);
            (c - (c0 + (ct - c0) * scale)).norm()
        });
        let max_raw_point_err = max_error(&points, &points_true, |x, xt| (x - xt).norm());
        eprintln!(
            "BA recovery: loss {initial_loss:.3e} → {final_loss:.3e}, max rotation error \
             {max_rot_deg:.2e}°, gauge scale {scale:.5}, max point error {max_point_err:.2e} \
             (raw {max_raw_point_err:.2e}), max centre error {max_centre_err:.2e} (scene size \
             {SCENE_SIZE})"
        );
        assert!(max_rot_deg < 0.05, "rotation error {max_rot_deg}°");
        assert!((scale - 1.0).abs() < 0.05, "scale drift {scale}");
        assert!(
            max_point_err < 1e-3 * SCENE_SIZE,
            "point error {max_point_err}"
        );
        assert!(
            max_centre_err < 1e-3 * SCENE_SIZE,
            "centre error {max_centre_err}"
        );
        assert!(final_loss < 1e-4 * initial_loss);
    }
}
