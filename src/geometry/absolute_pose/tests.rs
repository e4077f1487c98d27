//! Unit tests of the absolute pose: P3P roots, MSAC among outliers, distortion, the inlier floors,
//! refinement and the early-exit score, on seeded synthetic scenes.

use super::*;
use crate::camera::CameraModel;
use crate::geometry::pose::{centre, pose_from_rotation_centre};
use crate::ids::CameraId;
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// f = 500 px, 640×480; SIMPLE_RADIAL with `k` when given, else SIMPLE_PINHOLE.
fn camera(k: Option<f64>) -> Camera {
    let mut params = vec![500.0, 320.0, 240.0];
    params.extend(k);
    let model = [CameraModel::SimplePinhole, CameraModel::SimpleRadial][usize::from(k.is_some())];
    Camera::new(CameraId(1), model, 640, 480, params).unwrap()
}

fn random_pixel(rng: &mut ChaCha8Rng, camera: &Camera) -> Vector2<f64> {
    Vector2::new(
        rng.gen_range(0.0..camera.width as f64),
        rng.gen_range(0.0..camera.height as f64),
    )
}

/// Box–Muller: rand 0.8 has no normal distribution without rand_distr.
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.gen());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

struct Scene {
    truth: Isometry3<f64>,
    points: Vec<Vector3<f64>>,
    pixels: Vec<Vector2<f64>>,
    outliers: Vec<bool>,
}

/// `n` points seen anywhere in the image at depths 4–8 by a camera of random orientation in a
/// 10-unit box; pixels get `sigma` px of Gaussian noise, the `outlier(i)` ones a random pixel.
/// The random stream does not depend on `sigma`: the same seed gives the same points.
fn scene(
    seed: u64,
    camera: &Camera,
    n: usize,
    sigma: f64,
    outlier: impl Fn(usize) -> bool,
) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let axis = Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0)).normalize();
    let rotation = UnitQuaternion::from_scaled_axis(axis * rng.gen_range(0.0..3.1));
    let at = Vector3::from_fn(|_, _| rng.gen_range(-5.0..5.0));
    let truth = pose_from_rotation_centre(rotation, &Point3::from(at));
    let mut s = Scene {
        truth,
        points: vec![],
        pixels: vec![],
        outliers: vec![],
    };
    for i in 0..n {
        let bearing = camera.unproject(random_pixel(&mut rng, camera));
        let point_cam = bearing / bearing.z * rng.gen_range(4.0..8.0);
        s.points
            .push(truth.inverse_transform_vector(&(point_cam - truth.translation.vector)));
        let noisy = camera.project(point_cam).unwrap()
            + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * sigma;
        let wrong = random_pixel(&mut rng, camera);
        s.pixels.push(if outlier(i) { wrong } else { noisy });
        s.outliers.push(outlier(i));
    }
    s
}

fn correspondences(camera: &Camera, s: &Scene) -> Vec<PoseCorrespondence> {
    s.pixels
        .iter()
        .zip(&s.points)
        .map(|(&x, &p)| PoseCorrespondence::new(camera, x, p))
        .collect()
}

/// Rotation error (degrees) and camera-centre error over the depth of the scene's centroid.
fn pose_errors(estimate: &Isometry3<f64>, s: &Scene) -> (f64, f64) {
    let centroid = s.points.iter().sum::<Vector3<f64>>() / s.points.len() as f64;
    let depth = (s.truth.rotation * centroid + s.truth.translation.vector).z;
    let position = (centre(estimate) - centre(&s.truth)).norm() / depth;
    (
        estimate.rotation.angle_to(&s.truth.rotation).to_degrees(),
        position,
    )
}

/// RMS pixel error of the correspondences flagged in `mask` under `pose`.
fn rms(camera: &Camera, pose: &Isometry3<f64>, c: &[PoseCorrespondence], mask: &[bool]) -> f64 {
    let chosen: Vec<f64> = c
        .iter()
        .zip(mask)
        .filter(|(_, &b)| b)
        .map(|(x, _)| squared_reprojection_error(camera, pose, x))
        .collect();
    (chosen.iter().sum::<f64>() / chosen.len() as f64).sqrt()
}

/// (outliers rejected, inliers kept).
fn flags(s: &Scene, pose: &AbsolutePose) -> (usize, usize) {
    let both = s.outliers.iter().zip(&pose.inliers);
    (
        both.clone().filter(|(&o, &i)| o && !i).count(),
        both.filter(|(&o, &i)| !o && i).count(),
    )
}

#[test]
fn p3p_roots_include_the_true_pose() {
    let camera = camera(None);
    for seed in 0..40 {
        let s = scene(seed, &camera, 3, 0.0, |_| false);
        let c = correspondences(&camera, &s);
        let roots = p3p([&c[0], &c[1], &c[2]]);
        assert!(
            (1..=4).contains(&roots.len()),
            "seed {seed}: {} roots",
            roots.len()
        );
        let errors = roots.iter().map(|r| pose_errors(r, &s));
        let closest = errors.min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
        assert!(
            closest.0 < 1e-6 && closest.1 < 1e-8,
            "seed {seed}: closest root {closest:?}"
        );
        for (root, x) in roots.iter().flat_map(|r| c.iter().map(move |x| (r, x))) {
            let r = squared_reprojection_error(&camera, root, x);
            assert!(
                r < 1e-12,
                "seed {seed}: a root misses its sample by {r} px²"
            );
        }
    }
}

#[test]
fn msac_recovers_the_pose_among_40_percent_outliers() {
    let camera = camera(None);
    for seed in [11, 12, 13] {
        let s = scene(seed, &camera, 200, 1.0, |i| i % 5 < 2);
        let options = AbsolutePoseOptions {
            seed,
            ..Default::default()
        };
        let start = std::time::Instant::now();
        let pose = estimate_absolute_pose(&camera, &s.pixels, &s.points, &options).unwrap();
        let elapsed = start.elapsed();
        let ((rotation, position), (rejected, kept)) =
            (pose_errors(&pose.cam_from_world, &s), flags(&s, &pose));
        eprintln!("seed {seed}: {rotation:.4}°, centre off by {:.4}% of the depth, {rejected}/80 outliers rejected, {kept}/120 inliers kept, {elapsed:?}", 100.0 * position);
        assert!(
            rotation < 0.5 && position < 0.01,
            "seed {seed}: {rotation}°, {position}"
        );
        assert!(
            rejected >= 76 && kept >= 114,
            "seed {seed}: {rejected} rejected, {kept} kept"
        );
        assert_eq!(
            pose.num_inliers,
            pose.inliers.iter().filter(|&&b| b).count()
        );
        // Fitted to its inliers: no pose from a minimal sample does better than the truth.
        let c = correspondences(&camera, &s);
        let (fitted, truth) = (
            rms(&camera, &pose.cam_from_world, &c, &pose.inliers),
            rms(&camera, &s.truth, &c, &pose.inliers),
        );
        assert!(
            fitted <= truth,
            "seed {seed}: rms {fitted} px, {truth} at the truth"
        );
    }
}

#[test]
fn simple_radial_distortion_is_modelled() {
    let (radial, pinhole) = (camera(Some(-0.12)), camera(None));
    let s = scene(21, &radial, 200, 1.0, |i| i % 5 == 0);
    let options = AbsolutePoseOptions::default();
    let pose = estimate_absolute_pose(&radial, &s.pixels, &s.points, &options).unwrap();
    let ((rotation, position), (_, kept)) =
        (pose_errors(&pose.cam_from_world, &s), flags(&s, &pose));
    // Read through a pinhole, the same pixels are tens of pixels off towards the corners.
    let ignored = estimate_absolute_pose(&pinhole, &s.pixels, &s.points, &options).unwrap();
    let (rotation_ignored, position_ignored) = pose_errors(&ignored.cam_from_world, &s);
    eprintln!(
        "SIMPLE_RADIAL: {rotation:.4}°, {:.4}%, {kept}/160 kept; as a pinhole: {rotation_ignored:.4}°, {:.4}%, {} inliers",
        100.0 * position,
        100.0 * position_ignored,
        ignored.num_inliers
    );
    assert!(
        rotation < 0.2 && position < 0.005,
        "{rotation}°, {position}"
    );
    assert!(kept >= 152, "{kept} of 160 inliers kept");
    assert!(
        rotation_ignored > 3.0 * rotation && ignored.num_inliers < pose.num_inliers,
        "the distortion made no difference"
    );
}

#[test]
fn too_few_inliers_gives_none() {
    let camera = camera(None);
    let options = AbsolutePoseOptions::default();
    // 20 good correspondences of 40: a clean pose, but under the 30-inlier floor.
    let s = scene(31, &camera, 40, 1.0, |i| i >= 20);
    assert!(estimate_absolute_pose(&camera, &s.pixels, &s.points, &options).is_none());
    let lax = AbsolutePoseOptions {
        min_inliers: 15,
        ..Default::default()
    };
    let found = estimate_absolute_pose(&camera, &s.pixels, &s.points, &lax).unwrap();
    assert!(
        (20..=21).contains(&found.num_inliers),
        "{} inliers",
        found.num_inliers
    );
    // 40 good of 200: over the floor, under the 25% ratio.
    let s = scene(32, &camera, 200, 1.0, |i| i >= 40);
    assert!(estimate_absolute_pose(&camera, &s.pixels, &s.points, &options).is_none());
    let lax = AbsolutePoseOptions {
        min_inlier_ratio: 0.15,
        ..Default::default()
    };
    assert!(estimate_absolute_pose(&camera, &s.pixels, &s.points, &lax).is_some());
    // Malformed input.
    assert!(estimate_absolute_pose(&camera, &s.pixels, &s.points[1..], &lax).is_none());
    assert!(estimate_absolute_pose(&camera, &s.pixels[..2], &s.points[..2], &lax).is_none());
    let broken = Camera {
        params: vec![500.0],
        ..camera.clone()
    };
    assert!(estimate_absolute_pose(&broken, &s.pixels, &s.points, &lax).is_none());
}

#[test]
fn refinement_lowers_the_inliers_pixel_error() {
    for camera in [camera(None), camera(Some(-0.12))] {
        let s = scene(41, &camera, 100, 1.0, |_| false);
        let c = correspondences(&camera, &s);
        let all: Vec<&PoseCorrespondence> = c.iter().collect();
        let every = vec![true; c.len()];
        let rms = |pose: &Isometry3<f64>| rms(&camera, pose, &c, &every);
        let roots = p3p([&c[0], &c[1], &c[2]]);
        let minimal = roots
            .into_iter()
            .min_by(|a, b| rms(a).total_cmp(&rms(b)))
            .unwrap();
        let refined = refine_absolute_pose(&camera, &minimal, &all);
        let (before, after, truth) = (rms(&minimal), rms(&refined), rms(&s.truth));
        eprintln!(
            "{:?}: rms {before:.3} px from 3 points, {after:.3} refined, {truth:.3} at the truth",
            camera.model
        );
        assert!(
            after < before / 1.2 && after <= truth,
            "{:?}: {before} -> {after}",
            camera.model
        );

        // Exact pixels, from a pose 2° and 0.2 units off: back to the truth, which a wrong
        // Jacobian would not reach.
        let exact = scene(41, &camera, 100, 0.0, |_| false);
        let c = correspondences(&camera, &exact);
        let off = Isometry3::new(
            Vector3::new(0.2, -0.1, 0.1),
            Vector3::new(0.02, 0.03, -0.01),
        ) * s.truth;
        let back = refine_absolute_pose(&camera, &off, &c.iter().collect::<Vec<_>>());
        let (rotation, position) = pose_errors(&back, &exact);
        assert!(
            rotation < 1e-7 && position < 1e-9,
            "{:?}: {rotation}°, {position}",
            camera.model
        );
    }
}

#[test]
fn the_reported_pose_is_fitted_to_the_reported_inliers() {
    // A 3 px threshold with 1 px noise: the minimal pose's inliers miss true ones that the
    // refined pose admits, so MSAC's single refinement is fitted to another set.
    let camera = camera(None);
    let options = AbsolutePoseOptions {
        max_error_px: 3.0,
        seed: 7,
        ..Default::default()
    };
    for seed in [61, 62, 63] {
        let s = scene(seed, &camera, 300, 1.0, |i| i % 5 < 2);
        let pose = estimate_absolute_pose(&camera, &s.pixels, &s.points, &options).unwrap();
        let c = correspondences(&camera, &s);
        let inliers: Vec<&PoseCorrespondence> = c
            .iter()
            .zip(&pose.inliers)
            .filter(|(_, &b)| b)
            .map(|(x, _)| x)
            .collect();
        let again = refine_absolute_pose(&camera, &pose.cam_from_world, &inliers);
        let (reported, refit) = (
            rms(&camera, &pose.cam_from_world, &c, &pose.inliers),
            rms(&camera, &again, &c, &pose.inliers),
        );
        assert!(
            reported - refit < 1e-9 * reported,
            "seed {seed}: {reported} px, {refit} refit"
        );
    }
}

#[test]
fn the_jacobian_matches_central_differences() {
    for camera in [camera(None), camera(Some(-0.12))] {
        let s = scene(71, &camera, 20, 0.0, |_| false);
        let pose = Isometry3::new(
            Vector3::new(0.1, 0.2, -0.1),
            Vector3::new(0.01, -0.02, 0.03),
        ) * s.truth;
        for x in correspondences(&camera, &s) {
            let (residual, jacobian) = linearize(&camera, &pose, &x).unwrap();
            let pixel = |delta: Vector6<f64>| {
                let p = perturb(&pose, &delta) * Point3::from(x.point_world);
                camera.project(p.coords).unwrap() - x.pixel
            };
            assert!((pixel(Vector6::zeros()) - residual).norm() < 1e-12);
            for k in 0..6 {
                let h = Vector6::from_fn(|i, _| if i == k { 1e-6 } else { 0.0 });
                let numeric = (pixel(h) - pixel(-h)) / 2e-6;
                let error = (numeric - jacobian.column(k)).norm();
                assert!(
                    error < 1e-4 * (1.0 + numeric.norm()),
                    "{:?} column {k}: {error}",
                    camera.model
                );
            }
        }
    }
}

#[test]
fn early_exit_score_equals_the_full_msac_score() {
    let camera = camera(None);
    let s = scene(51, &camera, 120, 1.0, |i| i % 5 < 2);
    let c = correspondences(&camera, &s);
    let (estimator, threshold) = (AbsolutePoseEstimator { camera: &camera }, 144.0);
    let mut residuals = vec![0.0; c.len()];
    let mut exits = 0;
    for pose in (0..20).flat_map(|k| p3p([&c[3 * k], &c[3 * k + 1], &c[3 * k + 2]])) {
        estimator.residuals(&pose, &c, &mut residuals);
        let full = msac_score(&residuals, threshold);
        for bound in [f64::INFINITY, full.0, full.0 * 1.0001, full.0 * 0.5] {
            let early = estimator.bounded_score(&pose, &c, threshold, bound, &mut []);
            assert_eq!(early, (full.0 < bound).then_some(full), "bound {bound}");
            exits += usize::from(early.is_none());
        }
    }
    assert!(exits > 20, "{exits} early exits");
    let behind = PoseCorrespondence {
        point_world: -Vector3::z(),
        ..c[0]
    };
    assert_eq!(
        squared_reprojection_error(&camera, &Isometry3::identity(), &behind),
        f64::MAX
    );
}
