use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::geometry::essential::{essential_from_pose, squared_sampson_error};
use crate::geometry::fundamental::hartley_normalization;

mod scene;
use scene::*;

#[test]
fn uncalibrated_pair_gives_the_true_f_and_inliers() {
    for seed in [1, 2, 3] {
        let scene = scene(seed, Structure::General, 600, 0.5, 0.3, false);
        let result = run(&scene, &VerifyOptions::default());
        let g = &result.geometry;
        assert_eq!(
            g.config,
            TwoViewConfig::Uncalibrated,
            "seed {seed}: {result:?}"
        );
        assert!(!result.calibrated && result.inliers.essential.is_none());
        let (recall, precision) = recall_precision(&scene, g);
        assert!(
            recall >= 0.95 && precision >= 0.98,
            "seed {seed}: recall {recall}, precision {precision}"
        );
        let f = g.f.unwrap();
        // The epipolar constraint on the noise-free matches: Sampson distance well under 1 px.
        let rms = (scene
            .clean
            .iter()
            .map(|c| squared_sampson_error(&f, c))
            .sum::<f64>()
            / scene.clean.len() as f64)
            .sqrt();
        assert!(
            rms < 0.3,
            "seed {seed}: RMS Sampson error {rms} px on the clean matches"
        );
        // In pixels F's entries span six orders of magnitude and the few largest dominate this
        // distance (up to 0.084 over 60 seeds); in Hartley-normalized coordinates every entry
        // counts (up to 0.015 over the same seeds).
        let truth = true_fundamental(&scene);
        assert!(
            distance_up_to_sign(&f, &truth) < 0.15,
            "seed {seed}: F {f} vs {truth}"
        );
        let t1 = hartley_normalization(scene.clean.iter().map(|c| &c.x1)).unwrap();
        let t2 = hartley_normalization(scene.clean.iter().map(|c| &c.x2)).unwrap();
        let condition = |f: &Matrix3<f64>| {
            t2.try_inverse().unwrap().transpose() * f * t1.try_inverse().unwrap()
        };
        let conditioned = distance_up_to_sign(&condition(&f), &condition(&truth));
        assert!(
            conditioned < 0.02,
            "seed {seed}: normalized F differs by {conditioned}"
        );
        assert_eq!(g.e, Some(Matrix3::zeros()), "E is not estimated");
        assert_eq!(g.qvec, Some([0.0; 4]), "no pose without focal priors");
    }
}

#[test]
fn calibrated_pair_gives_the_true_pose() {
    for seed in [4, 5, 6] {
        let scene = scene(seed, Structure::General, 600, 0.5, 0.3, true);
        let result = run(&scene, &VerifyOptions::default());
        let g = &result.geometry;
        assert_eq!(
            g.config,
            TwoViewConfig::Calibrated,
            "seed {seed}: {result:?}"
        );
        let n = result.inliers;
        assert!(n.essential.unwrap() as f64 > 0.95 * n.fundamental.unwrap() as f64);
        let (recall, precision) = recall_precision(&scene, g);
        assert!(
            recall >= 0.95 && precision >= 0.98,
            "seed {seed}: recall {recall}, precision {precision}"
        );
        let (rotation_error, direction_error) = pose_errors(&scene, g);
        assert!(
            rotation_error < 0.5,
            "seed {seed}: rotation error {rotation_error}°"
        );
        assert!(
            direction_error < 2.0,
            "seed {seed}: translation error {direction_error}°"
        );
        assert!(
            (g.tvec.unwrap().norm() - 1.0).abs() < 1e-9,
            "unit translation"
        );
        let e = g.e.unwrap();
        let true_e = essential_from_pose(&scene.cam2_from_cam1);
        assert!(
            distance_up_to_sign(&e, &true_e) < 0.05,
            "seed {seed}: E {e} vs {true_e}"
        );
        assert!(distance_up_to_sign(&g.f.unwrap(), &true_fundamental(&scene)) < 0.15);
    }
}

#[test]
fn planar_and_panoramic_pairs_are_recognised() {
    use TwoViewConfig::{Panoramic, Planar, PlanarOrPanoramic};
    // COLMAP calls a calibrated homography a rotation when ‖ĤᵀĤ − I‖∞ < 1e-3; at 0.5 px noise
    // the estimated Ĥ of a pure rotation is 0.6–1.8e-3 from one (3 of 4 seeds read PLANAR), so
    // the PANORAMIC case is checked at 0.1 px, and at 0.5 px either reading is accepted.
    for (structure, noise, prior, expected) in [
        (Structure::Planar, 0.5, false, &[PlanarOrPanoramic][..]),
        (Structure::Rotation, 0.5, false, &[PlanarOrPanoramic]),
        (Structure::Planar, 0.5, true, &[Planar]),
        (Structure::Rotation, 0.1, true, &[Panoramic]),
        (Structure::Rotation, 0.5, true, &[Planar, Panoramic]),
    ] {
        let scene = scene(7, structure, 500, noise, 0.3, prior);
        let result = run(&scene, &VerifyOptions::default());
        let g = &result.geometry;
        let case = format!(
            "{structure:?}, {noise} px, prior {prior}: {:?}",
            result.inliers
        );
        assert!(expected.contains(&g.config), "{case}: {:?}", g.config);
        let (recall, precision) = recall_precision(&scene, g);
        // A plane or a rotation does not fix the epipolar geometry (the epipole is free, or E
        // has a second, twisted solution), and the band of the E or F that COLMAP keeps when it
        // has the most inliers catches outliers that the true geometry does not explain.
        let min_precision = 0.95;
        assert!(
            recall >= 0.95 && precision >= min_precision,
            "{case}: recall {recall}, precision {precision}"
        );
        if prior {
            let (rotation_error, direction_error) = pose_errors(&scene, g);
            assert!(
                rotation_error < 0.5,
                "{case}: rotation error {rotation_error}°"
            );
            assert!(
                direction_error < 2.0,
                "{case}: translation error {direction_error}°"
            );
            if g.config == Panoramic {
                assert_eq!(g.tvec, Some(Vector3::zeros()));
            }
        } else {
            // Without a prior: the larger of F's and H's inliers (ties to H), and no pose.
            let (f, h) = (result.inliers.fundamental, result.inliers.homography);
            assert_eq!(g.inlier_matches.len(), f.max(h).unwrap());
            assert_eq!(g.qvec, Some([0.0; 4]));
        }
    }
}

#[test]
fn too_few_or_random_matches_are_degenerate() {
    let (camera1, camera2) = cameras(true);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for n in [0, 10, 30] {
        let mut random = |w: f64, h: f64| -> Vec<[f64; 2]> {
            (0..n)
                .map(|_| [rng.gen_range(0.0..w), rng.gen_range(0.0..h)])
                .collect()
        };
        let (points1, points2) = (random(640.0, 480.0), random(800.0, 600.0));
        let matches: Vec<[u32; 2]> = (0..n as u32).map(|i| [i, i]).collect();
        let options = VerifyOptions::default();
        let pair = Pair {
            camera1: &camera1,
            camera2: &camera2,
            points1: &points1,
            points2: &points2,
            image_id1: ImageId(3),
            image_id2: ImageId(9),
        };
        let result = verify_pair_report(&pair, &matches, &options);
        let g = &result.geometry;
        assert_eq!(
            g.config,
            TwoViewConfig::Degenerate,
            "{n} matches: {:?}",
            result.inliers
        );
        assert!(g.inlier_matches.is_empty());
        assert_eq!((g.image_id1, g.image_id2), (ImageId(3), ImageId(9)));
        assert_eq!(g.f, Some(Matrix3::zeros()));
        let row = matcher_row(g.clone(), &options);
        assert_eq!(row.config, TwoViewConfig::Undefined);
    }
}

#[test]
fn bad_points_and_indices_are_dropped_without_panic() {
    let mut scene = scene(9, Structure::General, 300, 0.5, 0.3, true);
    let clean = run(&scene, &VerifyOptions::default());
    scene.points1.push([f64::NAN, 3.0]);
    scene.points2.push([f64::INFINITY, 3.0]);
    let (nan1, inf2) = (
        scene.points1.len() as u32 - 1,
        scene.points2.len() as u32 - 1,
    );
    for m in [
        [nan1, 0],
        [0, inf2],
        [u32::MAX, 0],
        [0, 100_000],
        [nan1, inf2],
    ] {
        scene.matches.push(m);
    }
    let result = run(&scene, &VerifyOptions::default());
    assert_eq!(result.dropped_matches, 5);
    assert_eq!(
        result.geometry, clean.geometry,
        "the valid matches decide alone"
    );
    // A camera whose focal prior is NaN is verified as uncalibrated.
    scene.camera2.camera.params[0] = f64::NAN;
    let result = run(&scene, &VerifyOptions::default());
    assert!(!result.calibrated);
    assert_eq!(result.geometry.config, TwoViewConfig::Uncalibrated);
    // Nothing valid at all.
    scene.points1.iter_mut().for_each(|p| p[0] = f64::NAN);
    let result = run(&scene, &VerifyOptions::default());
    assert_eq!(result.geometry.config, TwoViewConfig::Degenerate);
    assert_eq!(result.dropped_matches, scene.matches.len());
}

/// Inputs that break naive linear algebra: coincident, collinear, astronomically large or tiny
/// points, duplicated matches, and a camera that claims a prior but has no parameters.
#[test]
fn hostile_inputs_do_not_panic() {
    let (camera1, mut camera2) = cameras(true);
    camera2.camera.params.clear();
    let n = 60;
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let random: Vec<[f64; 2]> = (0..n)
        .map(|_| [rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0)])
        .collect();
    let cases: [(&str, Vec<[f64; 2]>); 5] = [
        ("coincident", vec![[10.0, 10.0]; n]),
        (
            "collinear",
            (0..n).map(|i| [i as f64, 2.0 * i as f64]).collect(),
        ),
        (
            "huge",
            (0..n)
                .map(|i| [1e300 * (i as f64 - 30.0), -1e300])
                .collect(),
        ),
        (
            "tiny",
            (0..n).map(|i| [1e-300 * i as f64, 1e-300]).collect(),
        ),
        ("random", random),
    ];
    let once = (0..n as u32).map(|i| [i, i]);
    let matches: Vec<[u32; 2]> = once.clone().chain(once).collect();
    for (name, points) in &cases {
        for other in [points, &cases[4].1] {
            let pair = Pair {
                camera1: &camera1,
                camera2: &camera2,
                points1: points,
                points2: other,
                image_id1: ImageId(1),
                image_id2: ImageId(2),
            };
            let result = verify_pair_report(&pair, &matches, &VerifyOptions::default());
            assert!(
                !result.calibrated,
                "{name}: a camera without parameters has no prior"
            );
            let g = &result.geometry;
            assert!(
                g.inlier_matches.iter().all(|m| matches.contains(m)),
                "{name}"
            );
            for m in [&g.f, &g.e, &g.h] {
                assert!(m.unwrap().iter().all(|v| v.is_finite()), "{name}: {g:?}");
            }
        }
    }
}

#[test]
fn same_seed_same_geometry() {
    let scene = scene(10, Structure::General, 400, 0.5, 0.3, true);
    let options = VerifyOptions::default();
    assert_eq!(run(&scene, &options), run(&scene, &options));
    let other = run(
        &scene,
        &VerifyOptions {
            seed: 99,
            ..options.clone()
        },
    );
    assert_eq!(other.geometry.config, TwoViewConfig::Calibrated);
}

/// The Sampson error against its definition: ε² / |∇ε|² with ε = x2ᵀ F x1 and the gradient
/// over the four pixel coordinates taken by central differences; and its meaning: the
/// first-order correction of the point by −ε ∇ε / |∇ε|² has squared length equal to the error
/// and leaves an epipolar residual of second order.
#[test]
fn sampson_error_is_the_first_order_geometric_error() {
    let scene = scene(11, Structure::General, 20, 0.5, 0.0, false);
    let f = true_fundamental(&scene) * 37.0; // any scale
    let epsilon =
        |p: &[f64; 4]| Vector3::new(p[2], p[3], 1.0).dot(&(f * Vector3::new(p[0], p[1], 1.0)));
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for c in &scene.clean {
        let offset = [(); 4].map(|_| rng.gen_range(-3.0..3.0));
        let p = [
            c.x1.x + offset[0],
            c.x1.y + offset[1],
            c.x2.x + offset[2],
            c.x2.y + offset[3],
        ];
        let h = 1e-4;
        let gradient: [f64; 4] = std::array::from_fn(|k| {
            let (mut plus, mut minus) = (p, p);
            plus[k] += h;
            minus[k] -= h;
            (epsilon(&plus) - epsilon(&minus)) / (2.0 * h)
        });
        let g2: f64 = gradient.iter().map(|g| g * g).sum();
        let e = epsilon(&p);
        let direct = e * e / g2;
        let moved = Correspondence {
            x1: Vector2::new(p[0], p[1]),
            x2: Vector2::new(p[2], p[3]),
        };
        let sampson = squared_sampson_error(&f, &moved);
        assert!(
            (sampson - direct).abs() <= 1e-6 * direct.max(1e-12),
            "{sampson} vs {direct}"
        );
        let corrected: [f64; 4] = std::array::from_fn(|k| p[k] - e * gradient[k] / g2);
        let length2: f64 = (0..4).map(|k| (corrected[k] - p[k]).powi(2)).sum();
        assert!((length2 - sampson).abs() <= 1e-6 * sampson.max(1e-12));
        assert!(
            epsilon(&corrected).abs() <= 1e-3 * e.abs().max(1e-12),
            "second order"
        );
    }
}

/// Why F's refit is reweighted: MSAC's inlier set holds the true matches and the outliers that
/// fall within the 4 px band (the ambiguous ones, 3–5 here), and with them the plain
/// eight-point fit is 1.5–1.9× further from the true F than on the true matches alone
/// (Sampson RMS on the noise-free matches); the reweighted fit is within 1.1× of that.
#[test]
fn the_refit_of_f_resists_the_outliers_within_the_band() {
    use crate::geometry::fundamental::{eight_point, refine_fundamental};
    for seed in [1, 2, 3] {
        let scene = scene(seed, Structure::General, 600, 0.5, 0.3, false);
        let pick = |with_ambiguous: bool| -> Vec<Correspondence> {
            scene
                .matches
                .iter()
                .enumerate()
                .filter(|(i, _)| scene.truth[*i] || (with_ambiguous && scene.ambiguous[*i]))
                .map(|(_, m)| Correspondence {
                    x1: Vector2::from(scene.points1[m[0] as usize]),
                    x2: Vector2::from(scene.points2[m[1] as usize]),
                })
                .collect()
        };
        let rms = |f: &Matrix3<f64>| {
            let sum: f64 = scene
                .clean
                .iter()
                .map(|c| squared_sampson_error(f, c))
                .sum();
            (sum / scene.clean.len() as f64).sqrt()
        };
        let (truth_only, with_band) = (pick(false), pick(true));
        assert!(
            with_band.len() > truth_only.len(),
            "seed {seed}: no ambiguous outlier"
        );
        let fit = |set: &[Correspondence],
                   refit: fn(&[&Correspondence]) -> Option<Matrix3<f64>>| {
            rms(&refit(&set.iter().collect::<Vec<_>>()).unwrap())
        };
        let reference = fit(&truth_only, eight_point);
        let plain = fit(&with_band, eight_point);
        let reweighted = fit(&with_band, refine_fundamental);
        assert!(
            reweighted < 1.5 * reference && reweighted < 0.8 * plain,
            "seed {seed}: reweighted {reweighted:.3} px, plain {plain:.3} px, true set {reference:.3} px"
        );
    }
}

/// The decision table against COLMAP's branches, on inlier counts alone.
#[test]
fn decisions_follow_colmap() {
    let o = VerifyOptions::default();
    let n = |e, f, h| ModelInliers {
        essential: e,
        fundamental: f,
        homography: h,
    };
    use Model::*;
    use TwoViewConfig::*;
    let calibrated = |e, f, h| decide_calibrated(&n(e, f, h), &o);
    assert_eq!(
        calibrated(Some(96), Some(100), Some(10)),
        Some((Calibrated, Fundamental)),
        "the larger set"
    );
    assert_eq!(
        calibrated(Some(95), Some(100), Some(10)),
        Some((Uncalibrated, Fundamental)),
        "strictly > 0.95"
    );
    assert_eq!(
        calibrated(Some(101), Some(100), Some(10)),
        Some((Calibrated, Essential))
    );
    assert_eq!(
        calibrated(Some(99), Some(100), Some(80)),
        Some((PlanarOrPanoramic, Fundamental))
    );
    assert_eq!(
        calibrated(Some(99), Some(100), Some(79)),
        Some((Calibrated, Fundamental)),
        "H/E = 0.798"
    );
    assert_eq!(
        calibrated(Some(100), Some(98), Some(120)),
        Some((PlanarOrPanoramic, Homography))
    );
    assert_eq!(
        calibrated(None, Some(100), Some(90)),
        Some((PlanarOrPanoramic, Fundamental))
    );
    assert_eq!(
        calibrated(Some(14), None, Some(20)),
        Some((PlanarOrPanoramic, Homography))
    );
    assert_eq!(calibrated(Some(14), Some(14), Some(14)), None);
    assert_eq!(calibrated(None, None, None), None);
    let uncalibrated = |f, h| decide_uncalibrated(&n(None, f, h), &o);
    assert_eq!(
        uncalibrated(Some(100), Some(80)),
        Some((Uncalibrated, Fundamental))
    );
    assert_eq!(
        uncalibrated(Some(100), Some(81)),
        Some((PlanarOrPanoramic, Fundamental))
    );
    assert_eq!(
        uncalibrated(Some(100), Some(100)),
        Some((PlanarOrPanoramic, Homography)),
        "H's inliers when at least as many"
    );
    assert_eq!(
        uncalibrated(None, Some(30)),
        Some((PlanarOrPanoramic, Homography))
    );
    assert_eq!(uncalibrated(Some(14), Some(14)), None);
}

/// `cargo test --release -- --ignored --nocapture bench`: the time of one pair of 2000 matches
/// with 30% outliers, calibrated and not (a printout, not a timed assertion).
#[test]
#[ignore]
fn bench_2000_matches() {
    for prior in [false, true] {
        let scene = scene(13, Structure::General, 2000, 0.5, 0.3, prior);
        let options = VerifyOptions::default();
        let start = std::time::Instant::now();
        let runs = 10;
        let mut result = None;
        for k in 0..runs {
            result = Some(run(
                &scene,
                &VerifyOptions {
                    seed: k,
                    ..options.clone()
                },
            ));
        }
        let per_pair = start.elapsed().as_secs_f64() / runs as f64;
        let result = result.unwrap();
        println!(
            "prior {prior}: {:.1} ms per pair, {:?}, {} inliers, counts {:?}",
            per_pair * 1e3,
            result.geometry.config,
            result.geometry.inlier_matches.len(),
            result.inliers
        );
    }
}
