//! Bundle adjustment through the Ceres bridge: residual convention against `Camera::project`,
//! robust recovery of rotations under gross outliers, focal refinement, and errors instead of aborts.

use std::time::Instant;

use glomesh::bridge::bundle_adjustment::{
    bundle_adjust, BundleAdjustmentOptions, Gauge, Observation,
};
use glomesh::bridge::solver::{
    BlockId, LinearSolver, Loss, Problem, SolverError, SolverOptions, Termination,
};
use glomesh::camera::{Camera, CameraModel};
use glomesh::geometry::centre;
use glomesh::ids::CameraId;
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector2, Vector3,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller: rand 0.8 without rand_distr.
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| gaussian(rng));
        if v.norm() > 1e-6 {
            return v.normalize();
        }
    }
}

/// A camera at `centre` looking at `target`, world z up, camera y down (SPEC §0).
fn look_at(centre: Vector3<f64>, target: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - centre).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Translation3::from(-(rotation * centre)), rotation)
}

fn test_cameras() -> Vec<Camera> {
    let id = CameraId(1);
    [
        (CameraModel::SimplePinhole, vec![500.0, 320.0, 240.0]),
        (CameraModel::Pinhole, vec![510.0, 490.0, 321.0, 239.0]),
        (CameraModel::SimpleRadial, vec![500.0, 320.0, 240.0, -0.08]),
        (CameraModel::Radial, vec![500.0, 320.0, 240.0, -0.1, 0.02]),
        (
            CameraModel::OpenCv,
            vec![510.0, 490.0, 321.0, 239.0, -0.1, 0.02, 0.001, -0.002],
        ),
    ]
    .into_iter()
    .map(|(model, params)| Camera::new(id, model, 640, 480, params).unwrap())
    .collect()
}

#[test]
fn reprojection_residual_matches_camera_project() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let pose = Isometry3::from_parts(
        Translation3::new(0.2, -0.1, 4.0),
        UnitQuaternion::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, -1.0, 0.2)), 0.4),
    );
    for camera in test_cameras() {
        let mut problem = Problem::new();
        let q = pose.rotation;
        let rotation = problem.add_block(&[q.w, q.i, q.j, q.k]).unwrap();
        let translation = problem
            .add_block(pose.translation.vector.as_slice())
            .unwrap();
        let intrinsics = problem.add_block(&camera.params).unwrap();
        problem.set_quaternion_manifold(rotation).unwrap();
        let mut expected = Vec::new();
        let mut ids = Vec::new();
        for k in 0..8 {
            let point = Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            let observed = Vector2::new(rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0));
            let block = problem.add_block(point.as_slice()).unwrap();
            // Alternate losses: the raw residual must not depend on the loss.
            let loss = [Loss::Trivial, Loss::Huber(1.0), Loss::Cauchy(2.0)][k % 3];
            ids.push(
                problem
                    .add_reprojection(
                        rotation,
                        translation,
                        block,
                        intrinsics,
                        camera.model,
                        observed,
                        loss,
                    )
                    .unwrap(),
            );
            let pixel = camera
                .project(pose.transform_point(&Point3::from(point)).coords)
                .unwrap();
            expected.push(pixel - observed);
        }
        let residuals = problem.residuals(false).unwrap();
        assert_eq!(residuals.len(), 2 * expected.len());
        for (id, e) in ids.iter().zip(&expected) {
            let range = problem.residual_range(*id).unwrap();
            let r = &residuals[range];
            assert!(
                (r[0] - e.x).abs() < 1e-9 && (r[1] - e.y).abs() < 1e-9,
                "{:?}: bridge {r:?} vs camera.rs {e}",
                camera.model
            );
        }
    }
}

/// A ring of 12 cameras (radius 6, heights ±0.8) around 500 points uniform in a ball of radius
/// 3.6, all points seen by all cameras. The wide field of view (f = 500 px on 1000×1000) and the
/// depth range 2.4–9.6 keep rotation apart from translation and give roll about the optical axis
/// leverage: 1 px noise alone leaves a few hundredths of a degree.
struct Scene {
    camera: Camera,
    poses: Vec<Isometry3<f64>>,
    points: Vec<Vector3<f64>>,
}

fn ring_scene(rng: &mut ChaCha8Rng, model: CameraModel, params: Vec<f64>) -> Scene {
    let camera = Camera::new(CameraId(1), model, 1000, 1000, params).unwrap();
    let poses = (0..12)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 12.0;
            let centre = Vector3::new(6.0 * a.cos(), 6.0 * a.sin(), 0.8 * (2.0 * a).sin());
            look_at(centre, Vector3::zeros())
        })
        .collect();
    let mut points = Vec::new();
    while points.len() < 500 {
        let p = Vector3::from_fn(|_, _| rng.gen_range(-3.6..3.6));
        if p.norm() < 3.6 {
            points.push(p);
        }
    }
    Scene {
        camera,
        poses,
        points,
    }
}

/// Observations with Gaussian pixel noise `sigma`; a fraction `outliers` of each image's
/// observations is pushed 20–100 px along a direction drawn once per image (±0.3 rad), so that the
/// outliers bias each camera differently, which a least-squares fit cannot average away.
fn observe(
    rng: &mut ChaCha8Rng,
    scene: &Scene,
    sigma: f64,
    outliers: f64,
) -> (Vec<Observation>, usize) {
    let mut observations = Vec::new();
    let mut num_outliers = 0;
    for (i, pose) in scene.poses.iter().enumerate() {
        let direction: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        for (j, point) in scene.points.iter().enumerate() {
            let pixel = scene
                .camera
                .project(pose.transform_point(&Point3::from(*point)).coords)
                .unwrap();
            assert!(pixel.x > 0.0 && pixel.x < 1000.0 && pixel.y > 0.0 && pixel.y < 1000.0);
            let mut noisy = pixel + sigma * Vector2::new(gaussian(rng), gaussian(rng));
            if rng.gen::<f64>() < outliers {
                let a = direction + rng.gen_range(-0.3..0.3);
                noisy += rng.gen_range(20.0..100.0) * Vector2::new(a.cos(), a.sin());
                num_outliers += 1;
            }
            observations.push(Observation {
                image: i,
                point: j,
                pixel: noisy,
            });
        }
    }
    (observations, num_outliers)
}

/// Rotations off by 1.5° about random axes, centres moved by 0.2 (3 % of the 6-unit ring
/// radius), points by N(0, 0.05²) per axis; the first pose stays exact (it is the gauge).
fn perturb(
    rng: &mut ChaCha8Rng,
    poses: &[Isometry3<f64>],
    points: &[Vector3<f64>],
) -> (Vec<Isometry3<f64>>, Vec<Vector3<f64>>) {
    let poses = poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            if i == 0 {
                return *pose;
            }
            let axis = Unit::new_normalize(random_unit(rng));
            let rotation =
                UnitQuaternion::from_axis_angle(&axis, 1.5_f64.to_radians()) * pose.rotation;
            let moved = centre(pose).coords + 0.2 * random_unit(rng);
            Isometry3::from_parts(Translation3::from(-(rotation * moved)), rotation)
        })
        .collect();
    let points = points
        .iter()
        .map(|p| p + 0.05 * Vector3::from_fn(|_, _| gaussian(rng)))
        .collect();
    (poses, points)
}

fn rotation_errors_deg(estimated: &[Isometry3<f64>], truth: &[Isometry3<f64>]) -> Vec<f64> {
    estimated
        .iter()
        .zip(truth)
        .map(|(e, t)| e.rotation.angle_to(&t.rotation).to_degrees())
        .collect()
}

/// Rotation errors after removing the best common world rotation G (the rotational gauge: a
/// reconstruction rotated by G has R'ᵢ = Rᵢ·Gᵀ). G is the chordal mean of R_gtᵢᵀ·R_estᵢ.
fn aligned_rotation_errors_deg(estimated: &[Isometry3<f64>], truth: &[Isometry3<f64>]) -> Vec<f64> {
    let offsets: Vec<Matrix3<f64>> = estimated
        .iter()
        .zip(truth)
        .map(|(e, t)| {
            (t.rotation.inverse() * e.rotation)
                .to_rotation_matrix()
                .into_inner()
        })
        .collect();
    let sum: Matrix3<f64> = offsets.iter().sum();
    let svd = sum.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let mean = u * d * v_t;
    offsets
        .iter()
        .map(|o| {
            Rotation3::from_matrix(&(o * mean.transpose()))
                .angle()
                .to_degrees()
        })
        .collect()
}

fn solver(linear_solver: LinearSolver) -> SolverOptions {
    SolverOptions {
        linear_solver,
        num_threads: 2,
        ..SolverOptions::default()
    }
}

#[test]
fn huber_recovers_rotations_under_outliers_where_least_squares_does_not() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let scene = ring_scene(
        &mut rng,
        CameraModel::Pinhole,
        vec![500.0, 500.0, 500.0, 500.0],
    );
    let (observations, num_outliers) = observe(&mut rng, &scene, 1.0, 0.08);
    let (init_poses, init_points) = perturb(&mut rng, &scene.poses, &scene.points);
    let initial = rotation_errors_deg(&init_poses, &scene.poses);

    let mut results = Vec::new();
    for loss in [Loss::Huber(1.0), Loss::Trivial] {
        let mut cameras = vec![scene.camera.clone()];
        let mut poses = init_poses.clone();
        let mut points = init_points.clone();
        let options = BundleAdjustmentOptions {
            loss,
            refine_focal: false,
            refine_extra: false,
            solver: solver(LinearSolver::SparseSchur),
            ..BundleAdjustmentOptions::default()
        };
        let start = Instant::now();
        let summary = bundle_adjust(
            &mut cameras,
            &vec![0; poses.len()],
            &mut poses,
            &mut points,
            &observations,
            &options,
        )
        .unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert!(summary.usable, "{summary:?}");
        assert!(summary.final_cost < summary.initial_cost);
        assert_eq!(
            cameras[0].params, scene.camera.params,
            "intrinsics were fixed"
        );
        assert_eq!(poses[0], init_poses[0], "the gauge pose is fixed");
        let raw = rotation_errors_deg(&poses[1..], &scene.poses[1..]);
        let raw_max = raw.iter().cloned().fold(0.0, f64::max);
        let errors = aligned_rotation_errors_deg(&poses, &scene.poses);
        let max = errors.iter().cloned().fold(0.0, f64::max);
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        println!(
            "{loss:?}: rotation error after gauge alignment max {max:.4}° mean {mean:.4}° \
             (unaligned max {raw_max:.4}°; initial max {:.2}°), \
             {} iterations, {:?}, cost {:.1} -> {:.1}, solve {:.3} s, wall {wall:.3} s, \
             {} observations ({num_outliers} outliers)",
            initial.iter().cloned().fold(0.0, f64::max),
            summary.iterations,
            summary.termination,
            summary.initial_cost,
            summary.final_cost,
            summary.time_s,
            observations.len(),
        );
        results.push((max, mean));
    }
    let (huber_max, _) = results[0];
    let (_, trivial_mean) = results[1];
    assert!(huber_max < 0.1, "Huber max rotation error {huber_max}°");
    assert!(
        trivial_mean > 0.1,
        "least squares should be pulled off by the outliers, mean error {trivial_mean}°"
    );
}

#[test]
fn refine_focal_recovers_a_perturbed_focal() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let scene = ring_scene(
        &mut rng,
        CameraModel::SimpleRadial,
        vec![500.0, 500.0, 500.0, -0.05],
    );
    let (observations, _) = observe(&mut rng, &scene, 0.5, 0.0);
    let (mut poses, mut points) = perturb(&mut rng, &scene.poses, &scene.points);
    let mut cameras = vec![scene.camera.clone()];
    cameras[0].params[0] = 520.0;
    cameras[0].params[3] = 0.0;
    let options = BundleAdjustmentOptions {
        refine_focal: true,
        refine_principal_point: false,
        refine_extra: true,
        solver: solver(LinearSolver::DenseSchur),
        ..BundleAdjustmentOptions::default()
    };
    let summary = bundle_adjust(
        &mut cameras,
        &vec![0; poses.len()],
        &mut poses,
        &mut points,
        &observations,
        &options,
    )
    .unwrap();
    let p = &cameras[0].params;
    println!(
        "focal 520 -> {:.4} (truth 500), k 0 -> {:.5} (truth -0.05), {} iterations, {:.3} s",
        p[0], p[3], summary.iterations, summary.time_s
    );
    assert!(summary.usable && summary.termination == Termination::Convergence);
    assert!((p[0] - 500.0).abs() < 1.0, "focal {}", p[0]);
    assert!((p[3] + 0.05).abs() < 2e-3, "k {}", p[3]);
    assert_eq!(
        (p[1], p[2]),
        (500.0, 500.0),
        "principal point must stay fixed"
    );
    let errors = rotation_errors_deg(&poses, &scene.poses);
    assert!(errors.iter().all(|&e| e < 0.05), "{errors:?}");
}

#[test]
fn bad_indices_and_sizes_are_errors_not_aborts() {
    let mut problem = Problem::new();
    let quat = problem.add_block(&[1.0, 0.0, 0.0, 0.0]).unwrap();
    let t = problem.add_block(&[0.0, 0.0, 1.0]).unwrap();
    let x = problem.add_block(&[0.0, 0.0, 1.0]).unwrap();
    let short = problem.add_block(&[0.0, 0.0]).unwrap();
    let k = problem.add_block(&[500.0, 320.0, 240.0]).unwrap();
    let pixel = Vector2::new(1.0, 2.0);
    let model = CameraModel::SimplePinhole;

    let err = problem
        .add_reprojection(quat, t, BlockId(99), k, model, pixel, Loss::Trivial)
        .unwrap_err();
    assert!(matches!(
        err,
        SolverError::UnknownBlock {
            index: 99,
            count: 5
        }
    ));
    let err = problem
        .add_reprojection(quat, t, short, k, model, pixel, Loss::Trivial)
        .unwrap_err();
    assert!(matches!(
        err,
        SolverError::BlockSize {
            got: 2,
            expected: 3,
            ..
        }
    ));
    // Intrinsics of the wrong model size.
    let err = problem
        .add_reprojection(quat, t, x, k, CameraModel::OpenCv, pixel, Loss::Trivial)
        .unwrap_err();
    assert!(err.to_string().contains("expected 8"), "{err}");
    // The same block twice would trip a Ceres CHECK.
    assert!(problem
        .add_bearing(t, t, BlockId(3), Vector3::x(), Loss::Trivial)
        .is_err());
    assert!(problem.set_quaternion_manifold(t).is_err());
    assert!(problem.set_values(t, &[1.0]).is_err());
    assert!(problem.set_lower_bound(t, 3, 0.0).is_err());
    assert!(problem.set_constant_coordinates(t, &[5]).is_err());
    assert!(problem.values(BlockId(5)).is_err());
    assert!(problem.add_block(&[]).is_err());
    assert!(problem
        .add_reprojection(quat, t, x, k, model, pixel, Loss::Huber(-1.0))
        .is_err());

    // A C++ exception (Ceres rejects the options) comes back as an error too.
    problem
        .add_reprojection(quat, t, x, k, model, pixel, Loss::Trivial)
        .unwrap();
    let bad = SolverOptions {
        function_tolerance: -1.0,
        ..SolverOptions::default()
    };
    let err = problem.solve(&bad).unwrap_err();
    assert!(matches!(err, SolverError::Cpp(_)), "{err}");
    println!("C++ error: {err}");
    // The problem is still usable afterwards.
    let summary = problem.solve(&solver(LinearSolver::DenseQr)).unwrap();
    assert!(summary.usable);

    // Bundle adjustment input errors.
    let mut cameras = test_cameras();
    let mut poses = vec![look_at(Vector3::new(0.0, -5.0, 0.0), Vector3::zeros())];
    let mut points = vec![Vector3::zeros()];
    let obs = [Observation {
        image: 0,
        point: 3,
        pixel,
    }];
    let err = bundle_adjust(
        &mut cameras,
        &[0],
        &mut poses,
        &mut points,
        &obs,
        &BundleAdjustmentOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("point 3"), "{err}");
    assert!(bundle_adjust(
        &mut cameras,
        &[7],
        &mut poses,
        &mut points,
        &[],
        &BundleAdjustmentOptions::default()
    )
    .is_err());
}

#[test]
fn bounds_constants_and_linear_solvers() {
    // A single bearing whose unconstrained optimum is s = −1: the lower bound must hold s at 1e-5.
    let mut problem = Problem::new();
    let centre = problem.add_block(&[0.0, 0.0, 0.0]).unwrap();
    let point = problem.add_block(&[1.0, 0.0, 0.0]).unwrap();
    let scale = problem.add_block(&[1.0]).unwrap();
    let unused = problem.add_block(&[3.0, 4.0]).unwrap();
    problem.set_constant(centre, true).unwrap();
    problem.set_constant(point, true).unwrap();
    problem.set_lower_bound(scale, 0, 1e-5).unwrap();
    let id = problem
        .add_bearing(centre, point, scale, -Vector3::x(), Loss::Trivial)
        .unwrap();
    assert_eq!(problem.residual_range(id), Some(0..3));
    // r = v − s(X − c) = (−1 − s, 0, 0) at s = 1.
    assert_eq!(problem.residuals(false).unwrap(), vec![-2.0, 0.0, 0.0]);
    let summary = problem.solve(&solver(LinearSolver::DenseQr)).unwrap();
    assert!(summary.usable, "{summary:?}");
    let s = problem.values(scale).unwrap()[0];
    assert!((s - 1e-5).abs() < 1e-9, "scale {s}");
    assert_eq!(problem.values(point).unwrap(), vec![1.0, 0.0, 0.0]);
    assert_eq!(problem.values(unused).unwrap(), vec![3.0, 4.0]);

    // The same small bundle adjustment through each Schur solver reaches the same cost.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scene = ring_scene(
        &mut rng,
        CameraModel::Pinhole,
        vec![500.0, 500.0, 500.0, 500.0],
    );
    let (observations, _) = observe(&mut rng, &scene, 1.0, 0.0);
    let (init_poses, init_points) = perturb(&mut rng, &scene.poses, &scene.points);
    let mut costs = Vec::new();
    for linear_solver in [
        LinearSolver::SparseSchur,
        LinearSolver::DenseSchur,
        LinearSolver::IterativeSchur,
    ] {
        let mut cameras = vec![scene.camera.clone()];
        let (mut poses, mut points) = (init_poses.clone(), init_points.clone());
        let options = BundleAdjustmentOptions {
            refine_focal: false,
            refine_extra: false,
            gauge: Gauge::FirstPoseAndScale,
            solver: SolverOptions {
                function_tolerance: 1e-10,
                ..solver(linear_solver)
            },
            ..BundleAdjustmentOptions::default()
        };
        let summary = bundle_adjust(
            &mut cameras,
            &vec![0; poses.len()],
            &mut poses,
            &mut points,
            &observations,
            &options,
        )
        .unwrap();
        println!(
            "{linear_solver:?}: cost {:.4} in {} iterations, {:.3} s",
            summary.final_cost, summary.iterations, summary.time_s
        );
        assert!(summary.usable);
        // FirstPoseAndScale holds one coordinate of the translation of the pose farthest from
        // the first, and no coordinate of the others.
        let centre = |p: &nalgebra::Isometry3<f64>| p.inverse().translation.vector;
        let far = (1..init_poses.len())
            .max_by(|&a, &b| {
                let da = (centre(&init_poses[a]) - centre(&init_poses[0])).norm();
                let db = (centre(&init_poses[b]) - centre(&init_poses[0])).norm();
                da.total_cmp(&db)
            })
            .unwrap();
        for (i, (pose, init)) in poses.iter().zip(&init_poses).enumerate().skip(1) {
            let moved = (pose.translation.vector - init.translation.vector).map(f64::abs);
            assert_eq!(moved.min() == 0.0, i == far, "pose {i}: {moved}");
        }
        costs.push(summary.final_cost);
    }
    for cost in &costs[1..] {
        assert!(
            (cost - costs[0]).abs() < 1e-4 * costs[0],
            "costs differ: {costs:?}"
        );
    }

    // Non-finite values never reach Ceres (under a manifold they abort the process there):
    // the block is refused.
    let mut problem = Problem::new();
    assert!(matches!(
        problem.add_block(&[f64::NAN, 0.0, 1.0]),
        Err(glomesh::bridge::solver::SolverError::InvalidInput(_))
    ));
    // A residual that turns non-finite (a point at the camera centre, depth 0) makes Ceres
    // fail the solve, not abort the process.
    let quat = problem.add_block(&[1.0, 0.0, 0.0, 0.0]).unwrap();
    let t = problem.add_block(&[0.0, 0.0, 1.0]).unwrap();
    let x = problem.add_block(&[0.0, 0.0, -1.0]).unwrap();
    let k = problem.add_block(&[500.0, 320.0, 240.0]).unwrap();
    problem
        .add_reprojection(
            quat,
            t,
            x,
            k,
            CameraModel::SimplePinhole,
            Vector2::new(1.0, 2.0),
            Loss::Trivial,
        )
        .unwrap();
    match problem.solve(&solver(LinearSolver::DenseQr)) {
        Ok(summary) => assert!(!summary.usable, "{summary:?}"),
        Err(err) => println!("depth 0 start: {err}"),
    }
}

#[test]
fn analytic_jacobians_match_autodiff() {
    use glomesh::bridge::solver::{analytic_jacobian_discrepancy, CostKind};
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    for camera in test_cameras() {
        for trial in 0..20 {
            // Unit quaternions and (trial ≥ 10) non-unit ones: the residual rotates by q/|q|.
            let scale = if trial < 10 {
                1.0
            } else {
                rng.gen_range(0.5..2.0)
            };
            let q =
                UnitQuaternion::from_scaled_axis(random_unit(&mut rng) * rng.gen_range(0.0..3.0));
            let t = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(3.0..6.0),
            );
            let x = Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0));
            let point_world = q.inverse() * (x - t);
            let mut values = vec![q.w * scale, q.i * scale, q.j * scale, q.k * scale];
            values.extend(t.iter());
            values.extend(point_world.iter());
            values.extend(camera.params.iter());
            let observed = Vector3::new(rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0), 0.0);
            let worst = analytic_jacobian_discrepancy(
                CostKind::Reprojection(camera.model),
                &values,
                observed,
            )
            .unwrap();
            assert!(worst < 1e-10, "{:?} trial {trial}: {worst}", camera.model);
        }
    }
    for _ in 0..20 {
        let mut values: Vec<f64> = (0..6).map(|_| rng.gen_range(-5.0..5.0)).collect();
        values.push(rng.gen_range(0.01..3.0));
        let worst =
            analytic_jacobian_discrepancy(CostKind::Bearing, &values, random_unit(&mut rng))
                .unwrap();
        assert!(worst < 1e-12, "bearing: {worst}");
    }
    for _ in 0..40 {
        let values: Vec<f64> = (0..6).map(|_| rng.gen_range(-5.0..5.0)).collect();
        let worst = analytic_jacobian_discrepancy(
            CostKind::ProjectedBearing,
            &values,
            random_unit(&mut rng),
        )
        .unwrap();
        assert!(worst < 1e-12, "projected bearing: {worst}");
    }
    assert!(analytic_jacobian_discrepancy(CostKind::Bearing, &[0.0; 3], Vector3::x()).is_err());
}

#[test]
fn intrinsics_padding_changes_nothing_but_the_schur_path() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scene = ring_scene(
        &mut rng,
        CameraModel::SimpleRadial,
        vec![500.0, 500.0, 500.0, -0.05],
    );
    let (observations, _) = observe(&mut rng, &scene, 0.5, 0.02);
    let (init_poses, init_points) = perturb(&mut rng, &scene.poses, &scene.points);
    let mut results = Vec::new();
    for pad_intrinsics in [true, false] {
        let mut cameras = vec![scene.camera.clone()];
        cameras[0].params[0] = 515.0;
        let mut poses = init_poses.clone();
        let mut points = init_points.clone();
        let options = BundleAdjustmentOptions {
            pad_intrinsics,
            solver: SolverOptions {
                linear_solver: LinearSolver::DenseSchur,
                ..SolverOptions::default()
            },
            ..BundleAdjustmentOptions::default()
        };
        let summary = bundle_adjust(
            &mut cameras,
            &vec![0; poses.len()],
            &mut poses,
            &mut points,
            &observations,
            &options,
        )
        .unwrap();
        assert!(summary.usable, "{summary:?}");
        assert_eq!(cameras[0].params.len(), 4, "the padding is not returned");
        results.push((cameras, poses, summary));
    }
    let (padded, plain) = (&results[0], &results[1]);
    println!(
        "padded: {} iterations cost {:.6}; plain: {} iterations cost {:.6}",
        padded.2.iterations, padded.2.final_cost, plain.2.iterations, plain.2.final_cost
    );
    assert!((padded.2.final_cost - plain.2.final_cost).abs() <= 1e-6 * plain.2.final_cost);
    for (a, b) in padded.0[0].params.iter().zip(&plain.0[0].params) {
        assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{a} vs {b}");
    }
    for (a, b) in padded.1.iter().zip(&plain.1) {
        assert!(a.rotation.angle_to(&b.rotation) < 1e-8);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-6);
    }
}
