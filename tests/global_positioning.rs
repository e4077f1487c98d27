//! Global positioning through the Ceres bridge: from a random start in [−100, 100]³ the centres
//! come back up to a similarity.

mod support;
use support::gaussian;

use std::time::Instant;

use glomesh::bridge::global_positioning::{
    global_positioning, linear_positions, random_positions, BearingObservation,
    GlobalPositioningOptions,
};
use glomesh::bridge::solver::SolverOptions;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Umeyama: (s, R, t) minimising Σ ‖dst − (s R src + t)‖².
fn similarity(src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> (f64, Matrix3<f64>, Vector3<f64>) {
    let n = src.len() as f64;
    let mean_src = src.iter().sum::<Vector3<f64>>() / n;
    let mean_dst = dst.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    let mut var_src = 0.0;
    for (s, d) in src.iter().zip(dst) {
        cov += (d - mean_dst) * (s - mean_src).transpose();
        var_src += (s - mean_src).norm_squared();
    }
    cov /= n;
    var_src /= n;
    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u.determinant() * v_t.determinant()) < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    let scale = (svd.singular_values.component_mul(&d.diagonal())).sum() / var_src;
    (scale, r, mean_dst - scale * r * mean_src)
}

#[test]
fn centres_recovered_up_to_similarity_from_random_start() {
    recover_centres(false, false);
}

/// The bounded scales make Ceres line-search every step; bisection there needs no gradients.
#[test]
fn centres_recovered_with_a_bisection_line_search() {
    recover_centres(false, true);
}

#[test]
fn centres_recovered_with_the_scales_eliminated() {
    recover_centres(true, false);
}

fn recover_centres(eliminate_scales: bool, bisection_line_search: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let num_images = 20;
    let centres_gt: Vec<Vector3<f64>> = (0..num_images)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-5.0..5.0)))
        .collect();
    let rotations: Vec<UnitQuaternion<f64>> = (0..num_images)
        .map(|_| {
            UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| rng.gen_range(-3.0..3.0)))
        })
        .collect();
    let points_gt: Vec<Vector3<f64>> = (0..300)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-8.0..8.0)))
        .collect();
    // Each point seen by 6 random images; bearings measured in the camera frame with ~0.1° noise,
    // then rotated to the world with the known rotation (v = Rᵀ·b, SPEC §2.4).
    let noise = 0.1_f64.to_radians();
    let mut observations = Vec::new();
    for (j, x) in points_gt.iter().enumerate() {
        for i in sample(&mut rng, num_images, 6) {
            let bearing_cam = rotations[i] * (x - centres_gt[i]).normalize();
            let noisy =
                (bearing_cam + noise * Vector3::from_fn(|_, _| gaussian(&mut rng))).normalize();
            observations.push(BearingObservation {
                image: i,
                point: j,
                bearing_world: rotations[i].inverse() * noisy,
            });
        }
    }

    let mut centres = random_positions(num_images, 100.0, 1);
    let mut points = random_positions(points_gt.len(), 100.0, 2);
    assert!(centres
        .iter()
        .flat_map(|c| c.iter())
        .all(|v| v.abs() <= 100.0));
    let options = GlobalPositioningOptions {
        solver: SolverOptions {
            num_threads: 2,
            bisection_line_search,
            ..GlobalPositioningOptions::default().solver
        },
        eliminate_scales,
        ..GlobalPositioningOptions::default()
    };
    let start = Instant::now();
    let out = global_positioning(&mut centres, &mut points, &observations, &options).unwrap();
    let wall = start.elapsed().as_secs_f64();
    let summary = &out.summary;
    assert!(summary.usable, "{summary:?}");
    assert_eq!(out.scales.len(), observations.len());
    assert_eq!(out.scales[0], 1.0, "first scale is the gauge");
    assert!(out.scales.iter().all(|&s| s >= 1e-5 - 1e-12));

    let (s, r, t) = similarity(&centres, &centres_gt);
    let aligned: Vec<Vector3<f64>> = centres.iter().map(|c| s * r * c + t).collect();
    let max_error = aligned
        .iter()
        .zip(&centres_gt)
        .map(|(a, g)| (a - g).norm())
        .fold(0.0, f64::max);
    // Rotations are known, so the alignment should need (almost) no rotation.
    let residual_rotation = nalgebra::Rotation3::from_matrix(&r).angle().to_degrees();
    let point_error = points
        .iter()
        .zip(&points_gt)
        .map(|(p, g)| (s * r * p + t - g).norm())
        .fold(0.0, f64::max);
    // Each scale is the best one for the final centre and point (explicit, or minimized out).
    for (obs, &scale) in observations.iter().zip(&out.scales).skip(1) {
        let d = points[obs.point] - centres[obs.image];
        let best = (obs.bearing_world.normalize().dot(&d) / d.norm_squared()).max(1e-5);
        assert!(
            (scale - best).abs() <= 1e-3 * best.max(1e-3),
            "scale {scale} vs best {best}"
        );
    }
    println!(
        "eliminate_scales {eliminate_scales}: centre error max {max_error:.4} (scene ±5), point error max {point_error:.4}, \
         alignment rotation {residual_rotation:.4}°, scale {s:.4}, {} iterations, {:?}, \
         cost {:.3e} -> {:.3e}, solve {:.3} s, wall {wall:.3} s",
        summary.iterations,
        summary.termination,
        summary.initial_cost,
        summary.final_cost,
        summary.time_s
    );
    assert!(max_error < 0.05, "centre error {max_error}");
    assert!(point_error < 0.25, "point error {point_error}");
    assert!(
        residual_rotation < 0.5,
        "alignment rotation {residual_rotation}°"
    );
}

/// A random scene: (centres, points, observations with exact world bearings), each point seen by
/// `views` images.
fn exact_scene(
    seed: u64,
    num_images: usize,
    num_points: usize,
    views: usize,
) -> (
    Vec<Vector3<f64>>,
    Vec<Vector3<f64>>,
    Vec<BearingObservation>,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let centres: Vec<Vector3<f64>> = (0..num_images)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-5.0..5.0)))
        .collect();
    let points: Vec<Vector3<f64>> = (0..num_points)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-8.0..8.0)))
        .collect();
    let mut observations = Vec::new();
    for (j, x) in points.iter().enumerate() {
        for i in sample(&mut rng, num_images, views) {
            observations.push(BearingObservation {
                image: i,
                point: j,
                bearing_world: (x - centres[i]) * rng.gen_range(0.5..2.0),
            });
        }
    }
    (centres, points, observations)
}

#[test]
fn linear_start_recovers_exact_centres_up_to_translation_and_scale() {
    let (centres_gt, points_gt, observations) = exact_scene(3, 12, 200, 4);
    let (centres, points) = linear_positions(12, 200, &observations, 0.9).unwrap();
    // Gauge: the first observation's ray has length 1.
    let first = &observations[0];
    let length = (points[first.point] - centres[first.image]).norm();
    assert!((length - 1.0).abs() < 1e-9, "first ray length {length}");
    // Rotations are known: only a translation and a positive scale separate the two.
    let (s, r, t) = similarity(&centres, &centres_gt);
    let rotation = nalgebra::Rotation3::from_matrix(&r).angle().to_degrees();
    assert!(rotation < 1e-6, "alignment rotation {rotation}°");
    assert!(s > 0.0);
    for (c, g) in centres.iter().zip(&centres_gt) {
        assert!((s * r * c + t - g).norm() < 1e-6, "{c} vs {g}");
    }
    for (p, g) in points.iter().zip(&points_gt) {
        assert!((s * r * p + t - g).norm() < 1e-6, "{p} vs {g}");
    }

    // From there, positioning (scales from the start, as the mapper runs it) stays put and
    // converges at once.
    let (mut c, mut p) = (centres.clone(), points.clone());
    let options = GlobalPositioningOptions {
        scales_from_start: true,
        eliminate_scales: true,
        ..GlobalPositioningOptions::default()
    };
    let out = global_positioning(&mut c, &mut p, &observations, &options).unwrap();
    assert!(out.summary.usable);
    assert!(out.summary.iterations <= 3, "{:?}", out.summary);
    for (a, b) in c.iter().zip(&centres) {
        assert!((a - b).norm() < 1e-6, "{a} moved from {b}");
    }
}

#[test]
fn linear_start_refuses_a_view_graph_the_points_split() {
    // Two scenes whose images share no point: their relative placement is undetermined.
    let (_, _, a) = exact_scene(4, 5, 60, 3);
    let (_, _, b) = exact_scene(5, 5, 60, 3);
    let mut observations = a;
    observations.extend(b.into_iter().map(|o| BearingObservation {
        image: o.image + 5,
        point: o.point + 60,
        ..o
    }));
    assert!(linear_positions(10, 120, &observations, 0.9).is_none());
    // One image cannot be positioned against anything.
    assert!(linear_positions(1, 0, &[], 0.9).is_none());
}
