//! Synthetic two-view scenes for the verification tests: random points (or a plane) seen by
//! two different pinhole cameras, with Gaussian pixel noise, outliers, and the ground truth.

use nalgebra::{
    Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector2, Vector3,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{Camera, CameraModel};
use crate::features::verify::*;
use crate::geometry::essential::{essential_from_pose, squared_sampson_error, Correspondence};
use crate::geometry::fundamental::fundamental_from_essential;
use crate::ids::{CameraId, ImageId};
use crate::io::colmap_db::{DbCamera, TwoViewGeometry};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Structure {
    /// Points at depths 4–10 with a baseline: an epipolar geometry.
    General,
    /// Points on one plane, with a baseline.
    Planar,
    /// Any points, no baseline: a panorama.
    Rotation,
}

pub struct Scene {
    pub camera1: DbCamera,
    pub camera2: DbCamera,
    pub points1: Vec<[f64; 2]>,
    pub points2: Vec<[f64; 2]>,
    pub matches: Vec<[u32; 2]>,
    /// Per match: whether it is a true correspondence (not an outlier).
    pub truth: Vec<bool>,
    /// Per match: an outlier that fits the true geometry within 4 px anyway (the true F's
    /// Sampson error, or the true H's transfer error for a rotation), which no verification
    /// can tell from an inlier: about 1.5% of random outliers fall into an epipolar band.
    pub ambiguous: Vec<bool>,
    /// Noise-free pixel positions of the true matches.
    pub clean: Vec<Correspondence>,
    pub cam2_from_cam1: Isometry3<f64>,
}

/// Two different cameras (sizes, focals, principal points), so that K1/K2 mix-ups show.
pub fn cameras(prior: bool) -> (DbCamera, DbCamera) {
    let camera1 = Camera::new(
        CameraId(1),
        CameraModel::SimplePinhole,
        640,
        480,
        vec![800.0, 320.0, 240.0],
    )
    .unwrap();
    let camera2 = Camera::new(
        CameraId(2),
        CameraModel::Pinhole,
        800,
        600,
        vec![700.0, 710.0, 410.0, 290.0],
    )
    .unwrap();
    let db = |camera| DbCamera {
        camera,
        prior_focal_length: prior,
    };
    (db(camera1), db(camera2))
}

/// A standard normal sample (Box–Muller; glomesh has no rand_distr).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.gen_range(f64::EPSILON..1.0);
    let v: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
    (-2.0 * u.ln()).sqrt() * v.cos()
}

pub fn inside(camera: &Camera, p: &Vector2<f64>) -> bool {
    p.x > 0.0 && p.y > 0.0 && p.x < camera.width as f64 && p.y < camera.height as f64
}

/// `n` matches of a scene seen by [`cameras`], Gaussian noise of `noise` px on every point
/// coordinate, a fraction `outliers` of the matches replaced by random points of image 2.
/// Image 2's keypoints are shuffled so that matches are not (i, i).
pub fn scene(
    seed: u64,
    structure: Structure,
    n: usize,
    noise: f64,
    outliers: f64,
    prior: bool,
) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (camera1, camera2) = cameras(prior);
    let rotation = UnitQuaternion::from_euler_angles(
        rng.gen_range(-0.1..0.1),
        rng.gen_range(-0.25..-0.1),
        rng.gen_range(-0.1..0.1),
    );
    let translation = match structure {
        Structure::Rotation => Vector3::zeros(),
        _ => Vector3::new(1.0, rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2)),
    };
    let cam2_from_cam1 = Isometry3::from_parts(Translation3::from(translation), rotation);
    let plane = Vector3::new(0.1, -0.2, 1.0).normalize();
    let mut clean = Vec::with_capacity(n);
    while clean.len() < n {
        let x1 = Vector2::new(rng.gen_range(1.0..639.0), rng.gen_range(1.0..479.0));
        let ray = camera1.camera.image_to_normalized(x1).push(1.0);
        let depth = match structure {
            Structure::Planar => 6.0 / plane.dot(&ray),
            _ => rng.gen_range(4.0..10.0),
        };
        let point = cam2_from_cam1 * Point3::from(ray * depth);
        if let Some(x2) = camera2.camera.project(point.coords) {
            if inside(&camera2.camera, &x2) {
                clean.push(Correspondence { x1, x2 });
            }
        }
    }
    let mut noisy = |x: &Vector2<f64>| {
        [
            x.x + noise * gaussian(&mut rng),
            x.y + noise * gaussian(&mut rng),
        ]
    };
    let points1: Vec<[f64; 2]> = clean.iter().map(|c| noisy(&c.x1)).collect();
    let mut in_order: Vec<[f64; 2]> = clean.iter().map(|c| noisy(&c.x2)).collect();
    let num_outliers = (n as f64 * outliers).round() as usize;
    let truth: Vec<bool> = (0..n).map(|i| i >= num_outliers).collect();
    for (p, _) in in_order.iter_mut().zip(&truth).filter(|(_, &t)| !t) {
        *p = [rng.gen_range(0.0..800.0), rng.gen_range(0.0..600.0)];
    }
    let ambiguous = ambiguous_outliers(
        &camera1,
        &camera2,
        &cam2_from_cam1,
        &points1,
        &in_order,
        &truth,
    );
    let mut permutation: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        permutation.swap(i, rng.gen_range(0..=i));
    }
    let mut points2 = vec![[0.0; 2]; n];
    for (i, &j) in permutation.iter().enumerate() {
        points2[j as usize] = in_order[i];
    }
    let matches = (0..n).map(|i| [i as u32, permutation[i]]).collect();
    Scene {
        camera1,
        camera2,
        points1,
        points2,
        matches,
        truth,
        ambiguous,
        clean,
        cam2_from_cam1,
    }
}

/// Per match, whether it is an outlier (`!truth`) that the true geometry explains within 4 px.
pub fn ambiguous_outliers(
    camera1: &DbCamera,
    camera2: &DbCamera,
    cam2_from_cam1: &Isometry3<f64>,
    points1: &[[f64; 2]],
    points2: &[[f64; 2]],
    truth: &[bool],
) -> Vec<bool> {
    let k1 = calibration_matrix(&camera1.camera);
    let k2 = calibration_matrix(&camera2.camera);
    let f = fundamental_from_essential(&essential_from_pose(cam2_from_cam1), &k1, &k2);
    let h = k2 * cam2_from_cam1.rotation.to_rotation_matrix().matrix() * k1.try_inverse().unwrap();
    let threshold = VerifyOptions::default().max_error.powi(2);
    (0..truth.len())
        .map(|i| {
            let c = Correspondence {
                x1: Vector2::from(points1[i]),
                x2: Vector2::from(points2[i]),
            };
            let error = match (&f, cam2_from_cam1.translation.vector.norm() > 0.0) {
                (Some(f), true) => squared_sampson_error(f, &c),
                _ => crate::geometry::homography::squared_transfer_error(&h, &c),
            };
            !truth[i] && error <= threshold
        })
        .collect()
}

pub fn run(scene: &Scene, options: &VerifyOptions) -> Verification {
    let pair = Pair {
        camera1: &scene.camera1,
        camera2: &scene.camera2,
        points1: &scene.points1,
        points2: &scene.points2,
        image_id1: ImageId(1),
        image_id2: ImageId(2),
    };
    verify_pair_report(&pair, &scene.matches, options)
}

/// (recall, precision) of the geometry's inliers against the scene's true matches; ambiguous
/// outliers (see [`Scene::ambiguous`]) count neither way.
pub fn recall_precision(scene: &Scene, geometry: &TwoViewGeometry) -> (f64, f64) {
    let label = |m: &[u32; 2]| (scene.truth[m[0] as usize], scene.ambiguous[m[0] as usize]);
    let hits = geometry
        .inlier_matches
        .iter()
        .filter(|m| label(m).0)
        .count();
    let misses = geometry
        .inlier_matches
        .iter()
        .filter(|m| label(m) == (false, false))
        .count();
    let positives = scene.truth.iter().filter(|&&t| t).count();
    (
        hits as f64 / positives as f64,
        hits as f64 / (hits + misses).max(1) as f64,
    )
}

pub fn true_fundamental(scene: &Scene) -> Matrix3<f64> {
    let k1 = calibration_matrix(&scene.camera1.camera);
    let k2 = calibration_matrix(&scene.camera2.camera);
    fundamental_from_essential(&essential_from_pose(&scene.cam2_from_cam1), &k1, &k2).unwrap()
}

/// Frobenius distance of two matrices at unit norm, the closer of the two signs.
pub fn distance_up_to_sign(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let (a, b) = (a.normalize(), b.normalize());
    (a - b).norm().min((a + b).norm())
}

/// Rotation error (degrees) and translation direction error (degrees) of the geometry's pose.
pub fn pose_errors(scene: &Scene, geometry: &TwoViewGeometry) -> (f64, f64) {
    let [w, x, y, z] = geometry.qvec.unwrap();
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    let truth = &scene.cam2_from_cam1;
    let rotation_error = rotation.angle_to(&truth.rotation).to_degrees();
    let t = geometry.tvec.unwrap();
    let direction_error = if truth.translation.vector.norm() == 0.0 {
        0.0
    } else {
        t.angle(&truth.translation.vector).to_degrees()
    };
    (rotation_error, direction_error)
}
