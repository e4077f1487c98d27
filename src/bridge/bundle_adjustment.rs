//! Bundle adjustment over COLMAP cameras: the common case built on [`Problem`]. Poses are
//! `cam_from_world` (x_cam = R·x_world + t, SPEC §0), one intrinsics block per entry of `cameras`
//! (share a camera between images by pointing several images at it).

use nalgebra::{Isometry3, Point3, Quaternion, UnitQuaternion, Vector2, Vector3};

use super::solver::{BlockId, Loss, Problem, SolverError, SolverOptions, SolverSummary};
use crate::camera::Camera;
use crate::geometry::{centre, pose_from_rotation_centre, rms_spread};

/// One 2D observation of a 3D point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Index into the pose (image) slice.
    pub image: usize,
    /// Index into the point slice.
    pub point: usize,
    /// Observed pixel, COLMAP convention (top-left pixel centre at (0.5, 0.5)).
    pub pixel: Vector2<f64>,
}

/// How the 7-dof similarity gauge of bundle adjustment is held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gauge {
    /// Nothing fixed by this wrapper (the caller holds poses or points constant).
    Free,
    /// First pose fixed (rotation and translation), SPEC §2.5 / GLOMAP, and the scale restored
    /// after the solve: the solution is scaled about the first camera's centre so that the RMS
    /// spread of the camera centres equals the input's (no residual changes: a similarity moves
    /// no projection). The scale is a one-dimensional null space in the solve, which
    /// Levenberg–Marquardt's damping only slows: three pre-training rounds on nerf-chair shrank
    /// the scene 128×, and an object-centric capture without a focal prior collapsed every
    /// camera and point into 1.4e-6 units. Holding it inside the solve instead
    /// ([`Gauge::FirstPoseAndScale`]) costs 4× per linear solve (Ceres' dynamic Schur path).
    /// Not restored when other poses are held constant (they already fix the scale).
    FirstPose,
    /// First pose fixed, and the scale held by one coordinate of another pose's translation (as
    /// COLMAP's incremental mapper does with its second image): the pose whose centre is farthest
    /// from the first's, and its coordinate k maximizing |R₂(c₁ − c₂)|ₖ, the one that changes most
    /// when the scene is scaled about the first camera.
    FirstPoseAndScale,
}

/// Options for [`bundle_adjust`].
#[derive(Clone, Debug, PartialEq)]
pub struct BundleAdjustmentOptions {
    /// Loss on the pixel residual; default Huber δ = 1 px, Ceres `HuberLoss(1.0)` (SPEC §2.5, GLOMAP).
    pub loss: Loss,
    /// Refine the rotations (all but the gauge's); default true. GLOMAP's staged bundle
    /// adjustment first solves with rotations held (`optimize_rotations = false`), then frees them.
    pub refine_rotations: bool,
    /// Refine focal length(s); default true (COLMAP `refine_focal_length`, GLOMAP
    /// `optimize_intrinsics`).
    pub refine_focal: bool,
    /// Refine the principal point; default false (COLMAP and GLOMAP).
    pub refine_principal_point: bool,
    /// Refine distortion parameters; default true (COLMAP `refine_extra_params`).
    pub refine_extra: bool,
    /// Refine 3D points; default true.
    pub refine_points: bool,
    /// Image indices whose poses are held constant (in addition to the gauge); default none.
    pub constant_poses: Vec<usize>,
    /// Point indices held constant; default none.
    pub constant_points: Vec<usize>,
    /// Pad each intrinsics block whose refined coordinates number 1 or 2 with free values the
    /// residual ignores, so that every camera-side block has tangent size 3 like rotations and
    /// translations. *Chosen* (not in COLMAP/GLOMAP): true. It changes no residual, gradient or
    /// step (the padding's Jacobian columns are zero), but lets Ceres use its fixed-size
    /// `SchurEliminator<2, 3, 3>` instead of `<2, 3, Dynamic>`: the linear solve of one
    /// iteration on sacre-coeur (10 cameras with focal + k1 free) went from 6.3 to ≈ 1.8 ms.
    pub pad_intrinsics: bool,
    /// Default [`Gauge::FirstPose`] (SPEC §2.5).
    pub gauge: Gauge,
    /// Default: [`SolverOptions::default`] with 200 iterations and function tolerance 1e-5
    /// (GLOMAP `BundleAdjusterOptions` and `OptimizationBaseOptions`).
    pub solver: SolverOptions,
}

impl Default for BundleAdjustmentOptions {
    fn default() -> Self {
        BundleAdjustmentOptions {
            loss: Loss::Huber(1.0),
            refine_rotations: true,
            refine_focal: true,
            refine_principal_point: false,
            refine_extra: true,
            refine_points: true,
            constant_poses: Vec::new(),
            constant_points: Vec::new(),
            pad_intrinsics: true,
            gauge: Gauge::FirstPose,
            solver: SolverOptions {
                max_iterations: 200,
                function_tolerance: 1e-5,
                ..SolverOptions::default()
            },
        }
    }
}

fn quaternion_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

fn invalid(message: String) -> SolverError {
    SolverError::InvalidInput(message)
}

/// Refines `cameras`, `cams_from_world` and `points_world` in place to minimise the robustified
/// pixel reprojection error of `observations`. `image_camera[i]` is the index into `cameras` of
/// image i's intrinsics. Returns the solver summary; the inputs are only written when Ceres reports
/// a usable solution.
pub fn bundle_adjust(
    cameras: &mut [Camera],
    image_camera: &[usize],
    cams_from_world: &mut [Isometry3<f64>],
    points_world: &mut [Vector3<f64>],
    observations: &[Observation],
    options: &BundleAdjustmentOptions,
) -> Result<SolverSummary, SolverError> {
    if image_camera.len() != cams_from_world.len() {
        return Err(invalid(format!(
            "{} images have poses but {} have a camera index",
            cams_from_world.len(),
            image_camera.len()
        )));
    }
    if let Some((i, &c)) = image_camera
        .iter()
        .enumerate()
        .find(|(_, &c)| c >= cameras.len())
    {
        return Err(invalid(format!(
            "image {i} uses camera {c}, but there are {} cameras",
            cameras.len()
        )));
    }
    for camera in cameras.iter() {
        if camera.params.len() != camera.model.num_params() {
            return Err(invalid(format!(
                "camera {:?} ({}) has {} parameters, expected {}",
                camera.id,
                camera.model.name(),
                camera.params.len(),
                camera.model.num_params()
            )));
        }
        if let Some(v) = camera.params.iter().find(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "camera {} has a parameter {v} (not finite)",
                camera.id
            )));
        }
    }
    // [`Problem`] refuses these too; checking here names the image or point instead of a block.
    for (i, pose) in cams_from_world.iter().enumerate() {
        let q = quaternion_wxyz(&pose.rotation);
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(q.iter().all(|v| v.is_finite()) && norm > super::solver::MIN_QUATERNION_NORM) {
            return Err(invalid(format!(
                "image {i}: quaternion {q:?} is not a rotation"
            )));
        }
        if !pose.translation.vector.iter().all(|v| v.is_finite()) {
            return Err(invalid(format!(
                "image {i}: translation {:?} is not finite",
                pose.translation.vector.as_slice()
            )));
        }
    }
    if let Some((j, p)) = points_world
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|v| v.is_finite()))
    {
        return Err(invalid(format!(
            "point {j}: position {:?} is not finite",
            p.as_slice()
        )));
    }

    let centres_before: Vec<Point3<f64>> = cams_from_world.iter().map(centre).collect();
    let mut problem = Problem::new();
    let mut camera_blocks = Vec::with_capacity(cameras.len());
    for camera in cameras.iter() {
        let mut values = camera.params.clone();
        values.resize(values.len() + intrinsics_padding(camera, options), 0.0);
        camera_blocks.push(problem.add_block(&values)?);
    }
    let mut pose_blocks = Vec::with_capacity(cams_from_world.len());
    for pose in cams_from_world.iter() {
        let rotation = problem.add_block(&quaternion_wxyz(&pose.rotation))?;
        let translation = problem.add_block(pose.translation.vector.as_slice())?;
        problem.set_quaternion_manifold(rotation)?;
        pose_blocks.push((rotation, translation));
    }
    let point_blocks = points_world
        .iter()
        .map(|p| problem.add_block(p.as_slice()))
        .collect::<Result<Vec<_>, _>>()?;

    for (k, obs) in observations.iter().enumerate() {
        let (rotation, translation) = *pose_blocks.get(obs.image).ok_or_else(|| {
            invalid(format!(
                "observation {k} refers to image {}, but there are {} poses",
                obs.image,
                pose_blocks.len()
            ))
        })?;
        let point = *point_blocks.get(obs.point).ok_or_else(|| {
            invalid(format!(
                "observation {k} refers to point {}, but there are {} points",
                obs.point,
                point_blocks.len()
            ))
        })?;
        let camera = image_camera[obs.image];
        problem.add_reprojection(
            rotation,
            translation,
            point,
            camera_blocks[camera],
            cameras[camera].model,
            obs.pixel,
            options.loss,
        )?;
    }

    hold_intrinsics(&mut problem, cameras, &camera_blocks, options)?;

    let mut constant_poses = options.constant_poses.clone();
    if matches!(options.gauge, Gauge::FirstPose | Gauge::FirstPoseAndScale)
        && !pose_blocks.is_empty()
    {
        constant_poses.push(0);
    }
    for &i in &constant_poses {
        let (rotation, translation) = *pose_blocks.get(i).ok_or_else(|| {
            invalid(format!(
                "constant pose {i} out of range ({} poses)",
                pose_blocks.len()
            ))
        })?;
        problem.set_constant(rotation, true)?;
        problem.set_constant(translation, true)?;
    }
    if options.gauge == Gauge::FirstPoseAndScale && cams_from_world.len() >= 2 {
        // The image farthest from the first holds the scale: the longer the baseline, the
        // better one coordinate of its translation pins the scale (a short one leaves a
        // nearly-null direction that LM crawls along).
        let first = centre(&cams_from_world[0]);
        let (second, _) = cams_from_world
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(i, _)| !options.constant_poses.contains(i))
            .map(|(i, pose)| (i, (centre(pose) - first).norm()))
            .fold((1, f64::NEG_INFINITY), |best, cur| {
                if cur.1 > best.1 {
                    cur
                } else {
                    best
                }
            });
        let baseline_cam2 =
            cams_from_world[second].rotation * (first - centre(&cams_from_world[second]));
        let k = baseline_cam2.iamax();
        problem.set_constant_coordinates(pose_blocks[second].1, &[k])?;
    }
    if !options.refine_rotations {
        for &(rotation, _) in &pose_blocks {
            problem.set_constant(rotation, true)?;
        }
    }
    if !options.refine_points {
        for &block in &point_blocks {
            problem.set_constant(block, true)?;
        }
    }
    for &j in &options.constant_points {
        let block = *point_blocks.get(j).ok_or_else(|| {
            invalid(format!(
                "constant point {j} out of range ({} points)",
                point_blocks.len()
            ))
        })?;
        problem.set_constant(block, true)?;
    }

    let summary = problem.solve(&options.solver)?;
    if !summary.usable {
        return Ok(summary);
    }
    for (camera, &block) in cameras.iter_mut().zip(&camera_blocks) {
        let mut values = problem.values(block)?;
        values.truncate(camera.model.num_params());
        camera.params = values;
    }
    for (pose, &(rotation, translation)) in cams_from_world.iter_mut().zip(&pose_blocks) {
        let q = problem.values(rotation)?;
        let t = problem.values(translation)?;
        pose.rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
        pose.translation.vector = Vector3::new(t[0], t[1], t[2]);
    }
    for (point, &block) in points_world.iter_mut().zip(&point_blocks) {
        let p = problem.values(block)?;
        *point = Vector3::new(p[0], p[1], p[2]);
    }
    if options.gauge == Gauge::FirstPose && options.constant_poses.is_empty() {
        restore_scale(rms_spread(&centres_before), cams_from_world, points_world);
    }
    Ok(summary)
}

/// Scales the scene about the first camera's centre so that the camera centres' RMS spread is
/// `spread`; the first pose is left untouched (bit for bit). Nothing changes when either spread
/// is zero or not finite (one camera, or a solve that already failed its own checks).
fn restore_scale(
    spread: f64,
    cams_from_world: &mut [Isometry3<f64>],
    points_world: &mut [Vector3<f64>],
) {
    let centres: Vec<Point3<f64>> = cams_from_world.iter().map(centre).collect();
    let Some(&first) = centres.first() else {
        return;
    };
    let now = rms_spread(&centres);
    if !(spread > 0.0 && spread.is_finite() && now > 0.0 && now.is_finite()) {
        return;
    }
    let s = spread / now;
    for (pose, c) in cams_from_world.iter_mut().zip(&centres).skip(1) {
        *pose = pose_from_rotation_centre(pose.rotation, &(first + s * (c - first)));
    }
    for x in points_world.iter_mut() {
        *x = first.coords + s * (*x - first.coords);
    }
}

/// Coordinates of `camera`'s intrinsics that `options` refine.
fn refined_intrinsics(camera: &Camera, options: &BundleAdjustmentOptions) -> usize {
    let model = camera.model;
    let mut refined = 0;
    if options.refine_focal {
        refined += model.num_focal_params();
    }
    if options.refine_principal_point {
        refined += 2;
    }
    if options.refine_extra {
        refined += model.extra_param_range().len();
    }
    refined
}

/// Padding values for `camera`'s block (see [`BundleAdjustmentOptions::pad_intrinsics`]).
fn intrinsics_padding(camera: &Camera, options: &BundleAdjustmentOptions) -> usize {
    let refined = refined_intrinsics(camera, options);
    if options.pad_intrinsics && (1..3).contains(&refined) {
        3 - refined
    } else {
        0
    }
}

/// Focal, principal point and distortion coordinates that the options keep fixed.
fn hold_intrinsics(
    problem: &mut Problem,
    cameras: &[Camera],
    camera_blocks: &[BlockId],
    options: &BundleAdjustmentOptions,
) -> Result<(), SolverError> {
    for (camera, &block) in cameras.iter().zip(camera_blocks) {
        let model = camera.model;
        let num_focal = model.num_focal_params();
        let mut fixed = Vec::new();
        if !options.refine_focal {
            fixed.extend(0..num_focal);
        }
        if !options.refine_principal_point {
            fixed.extend(num_focal..num_focal + 2);
        }
        if !options.refine_extra {
            fixed.extend(model.extra_param_range());
        }
        if !fixed.is_empty() {
            problem.set_constant_coordinates(block, &fixed)?;
        }
    }
    Ok(())
}
