//! The global mapper on synthetic COLMAP databases: a seeded ring of cameras around a point
//! cloud, true matches with 1 px (σ) Gaussian noise and 20% outlier matches mixed into the
//! two-view geometries, so relative-pose MSAC has to reject them. Poses are checked against the
//! ground truth after a Sim(3) alignment; bad inputs must give clear errors or the largest part.
mod support;
use support::{gaussian, look_at, verified_pair};

use std::path::Path;

use glomesh::camera::{Camera, CameraModel};
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::ids::{CameraId, ImageId};
use glomesh::io::colmap_db::{
    ColmapDatabase, DatabaseWriter, DbCamera, DbImage, Keypoints, TwoViewConfig, TwoViewGeometry,
};
use glomesh::sfm::{run_global_sfm, Progress, SfmError, SfmOptions, SfmResult};
use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WIDTH: u64 = 640;
const HEIGHT: u64 = 480;
const FOCAL: f64 = 450.0;

struct Spec {
    num_cameras: usize,
    num_points: usize,
    seed: u64,
    /// Whether images a < b are matched.
    paired: fn(usize, usize, usize) -> bool,
    /// Whether the pair a < b is stored as PLANAR_OR_PANORAMIC (else CALIBRATED).
    ambiguous: fn(usize, usize) -> bool,
    /// Camera centre of image k (of n).
    centre: fn(usize, usize, &mut ChaCha8Rng) -> Vector3<f64>,
    /// Write two_view_geometries (else only raw matches).
    geometries: bool,
    /// Focal stored in the database and whether it is a prior.
    db_focal: f64,
    prior_focal_length: bool,
    /// The point image k looks at.
    target: fn(usize, &mut ChaCha8Rng) -> Vector3<f64>,
    /// Store each verified pair's true fundamental matrix (what focal calibration reads).
    fundamental: bool,
    /// At most this many true matches are kept for the pair a < b.
    match_cap: fn(usize, usize) -> usize,
}

impl Default for Spec {
    fn default() -> Self {
        Spec {
            num_cameras: 30,
            num_points: 600,
            seed: 7,
            paired: ring_neighbours,
            ambiguous: |_, _| false,
            centre: ring_centre,
            geometries: true,
            db_focal: FOCAL,
            prior_focal_length: true,
            target: |_, rng| Vector3::from_fn(|_, _| rng.gen_range(-0.3..0.3)),
            fundamental: false,
            match_cap: |_, _| usize::MAX,
        }
    }
}

/// Each image matched with the next three around the ring.
fn ring_neighbours(a: usize, b: usize, n: usize) -> bool {
    let d = b - a;
    d <= 3 || n - d <= 3
}

fn ring_centre(k: usize, n: usize, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let angle = std::f64::consts::TAU * k as f64 / n as f64;
    Vector3::new(
        5.0 * angle.cos(),
        rng.gen_range(-1.0..1.0),
        5.0 * angle.sin(),
    )
}

struct Scene {
    /// (name, ground-truth cam_from_world) per image.
    poses: Vec<(String, Isometry3<f64>)>,
    /// Per image: the true point of each keypoint (None for distractors).
    keypoint_point: Vec<Vec<Option<usize>>>,
}

/// Writes the database for `spec` and returns the ground truth.
fn write_scene(path: &Path, spec: &Spec) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let truth = Camera::new(
        CameraId(1),
        CameraModel::SimpleRadial,
        WIDTH,
        HEIGHT,
        vec![FOCAL, 320.0, 240.0, 0.01],
    )
    .unwrap();
    let points: Vec<Vector3<f64>> = (0..spec.num_points)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-2.0..2.0)))
        .collect();
    let mut writer = DatabaseWriter::create(path).unwrap();
    let mut db_camera = truth.clone();
    db_camera.params[0] = spec.db_focal;
    writer
        .add_camera(&DbCamera {
            camera: db_camera,
            prior_focal_length: spec.prior_focal_length,
        })
        .unwrap();

    let n = spec.num_cameras;
    let mut poses = Vec::new();
    let mut keypoint_point: Vec<Vec<Option<usize>>> = Vec::new();
    // Per image: point index → keypoint index.
    let mut keypoint_of: Vec<std::collections::HashMap<usize, u32>> = Vec::new();
    for k in 0..n {
        let centre = (spec.centre)(k, n, &mut rng);
        let target = (spec.target)(k, &mut rng);
        let pose = look_at(centre, target);
        let mut entries: Vec<(Option<usize>, Vector2<f64>)> = Vec::new();
        for (p, x) in points.iter().enumerate() {
            let Some(pixel) = truth.project((pose * Point3::from(*x)).coords) else {
                continue;
            };
            let noisy = pixel + Vector2::new(gaussian(&mut rng), gaussian(&mut rng));
            if noisy.x > 0.0 && noisy.y > 0.0 && noisy.x < WIDTH as f64 && noisy.y < HEIGHT as f64 {
                entries.push((Some(p), noisy));
            }
        }
        // Distractor keypoints that match nothing real.
        for _ in 0..entries.len() / 10 {
            let xy = Vector2::new(
                rng.gen_range(0.0..WIDTH as f64),
                rng.gen_range(0.0..HEIGHT as f64),
            );
            entries.push((None, xy));
        }
        entries.shuffle(&mut rng);
        let xy: Vec<[f32; 2]> = entries
            .iter()
            .map(|(_, v)| [v.x as f32, v.y as f32])
            .collect();
        let id = ImageId(k as u32 + 1);
        let name = format!("{k:03}.png");
        writer
            .add_image(&DbImage::new(id, name.clone(), CameraId(1)))
            .unwrap();
        writer.add_keypoints(id, &Keypoints::from_xy(&xy)).unwrap();
        keypoint_of.push(
            entries
                .iter()
                .enumerate()
                .filter_map(|(kp, (p, _))| p.map(|p| (p, kp as u32)))
                .collect(),
        );
        keypoint_point.push(entries.iter().map(|(p, _)| *p).collect());
        poses.push((name, pose));
    }

    for a in 0..n {
        for b in a + 1..n {
            if !(spec.paired)(a, b, n) {
                continue;
            }
            let mut matches: Vec<[u32; 2]> = keypoint_of[a]
                .iter()
                .filter_map(|(p, &ka)| keypoint_of[b].get(p).map(|&kb| [ka, kb]))
                .collect();
            matches.sort_unstable();
            let cap = (spec.match_cap)(a, b);
            if cap < matches.len() {
                // A random subset: each pair keeps other features of the image.
                matches.shuffle(&mut rng);
                matches.truncate(cap);
                matches.sort_unstable();
            }
            if matches.is_empty() {
                continue;
            }
            // 20% of all matches are outliers: one wrong match per four true ones.
            let (na, nb) = (
                keypoint_point[a].len() as u32,
                keypoint_point[b].len() as u32,
            );
            for _ in 0..matches.len() / 4 {
                matches.push([rng.gen_range(0..na), rng.gen_range(0..nb)]);
            }
            matches.shuffle(&mut rng);
            let (ia, ib) = (ImageId(a as u32 + 1), ImageId(b as u32 + 1));
            writer.add_matches(ia, ib, &matches).unwrap();
            if spec.geometries {
                let mut geometry = verified_pair(
                    ia,
                    ib,
                    if (spec.ambiguous)(a, b) {
                        TwoViewConfig::PlanarOrPanoramic
                    } else {
                        TwoViewConfig::Calibrated
                    },
                    matches,
                );
                if spec.fundamental {
                    geometry.f = Some(fundamental(&truth, &poses[a].1, &poses[b].1));
                }
                writer.add_two_view_geometry(&geometry).unwrap();
            }
        }
    }
    writer.finish().unwrap();
    Scene {
        poses,
        keypoint_point,
    }
}

/// F with x_bᵀ·F·x_a = 0 in pixels for two poses of `camera` (no distortion term: the
/// fixture's k = 0.01 moves a pixel by well under the calibration's tolerance).
fn fundamental(
    camera: &Camera,
    cam_a_from_world: &Isometry3<f64>,
    cam_b_from_world: &Isometry3<f64>,
) -> nalgebra::Matrix3<f64> {
    let b_from_a = cam_b_from_world * cam_a_from_world.inverse();
    let t = b_from_a.translation.vector;
    let essential = t.cross_matrix() * b_from_a.rotation.to_rotation_matrix().matrix();
    let (f, cx, cy) = (camera.params[0], camera.params[1], camera.params[2]);
    let k = nalgebra::Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0);
    let k_inv = k.try_inverse().unwrap();
    k_inv.transpose() * essential * k_inv
}

fn map(spec: &Spec) -> (Scene, Result<SfmResult, SfmError>) {
    map_with(spec, &SfmOptions::default())
}

fn map_with(spec: &Spec, options: &SfmOptions) -> (Scene, Result<SfmResult, SfmError>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("database.db");
    let scene = write_scene(&path, spec);
    let database = ColmapDatabase::open(&path).unwrap();
    let result = run_global_sfm(&database, options, Progress::Hidden);
    (scene, result)
}

/// The model's rotations are within `max_deg` of the ground truth after Sim(3) alignment.
fn assert_rotations_within(scene: &Scene, result: &SfmResult, max_deg: f64) {
    let comparison = compare_poses(
        &scene.poses,
        &estimated_poses(result),
        &PoseMetricsOptions::default(),
    )
    .unwrap();
    assert!(
        comparison.rotation_error_deg.max < max_deg,
        "{:?}",
        comparison.rotation_error_deg
    );
}

fn estimated_poses(result: &SfmResult) -> Vec<(String, Isometry3<f64>)> {
    result.model.named_poses()
}

/// RMS distance of the ground-truth centres to their mean (the scale `compare_poses` uses).
fn extent(poses: &[(String, Isometry3<f64>)]) -> f64 {
    let centres: Vec<_> = poses
        .iter()
        .map(|(_, p)| glomesh::geometry::centre(p).coords)
        .collect();
    let mean = centres.iter().sum::<Vector3<f64>>() / centres.len() as f64;
    (centres
        .iter()
        .map(|c| (c - mean).norm_squared())
        .sum::<f64>()
        / centres.len() as f64)
        .sqrt()
}

/// Fraction of model points whose observations all see one true point.
fn pure_fraction(scene: &Scene, result: &SfmResult) -> f64 {
    let index: std::collections::HashMap<ImageId, usize> = result
        .model
        .images
        .values()
        .map(|im| {
            let k: usize = im.name[..3].parse().unwrap();
            (im.id, k)
        })
        .collect();
    let pure = result
        .model
        .points
        .values()
        .filter(|p| {
            let truths: Vec<_> = p
                .track
                .iter()
                .map(|(id, kp)| scene.keypoint_point[index[id]][*kp as usize])
                .collect();
            truths[0].is_some() && truths.iter().all(|t| *t == truths[0])
        })
        .count();
    pure as f64 / result.model.points.len() as f64
}

#[test]
fn ring_scene_with_outliers_is_recovered_up_to_similarity() {
    let spec = Spec::default();
    let (scene, result) = map(&spec);
    let result = result.unwrap();
    let stats = &result.stats;
    assert_eq!(stats.registered_images, spec.num_cameras, "{stats:#?}");
    assert!(stats.points >= spec.num_points / 2, "{stats:#?}");
    let comparison = compare_poses(
        &scene.poses,
        &estimated_poses(&result),
        &PoseMetricsOptions::default(),
    )
    .unwrap();
    let size = extent(&scene.poses);
    assert!(
        comparison.rotation_error_deg.max < 0.1,
        "rotation errors {:?}",
        comparison.rotation_error_deg
    );
    assert!(
        comparison.centre_error.max < 0.005 * size,
        "centre errors {:?}, scene size {size}",
        comparison.centre_error
    );
    // 1 px σ noise: the mean 2-D error of a good fit is about 1.25·σ·√(1 − dof share).
    assert!(
        stats.mean_reprojection_error_px > 0.5 && stats.mean_reprojection_error_px < 1.5,
        "{}",
        stats.mean_reprojection_error_px
    );
    let pure = pure_fraction(&scene, &result);
    assert!(pure > 0.99, "only {pure} of the points are outlier-free");
    let focal = result.model.cameras.values().next().unwrap().params[0];
    assert!((focal - FOCAL).abs() < 1.0, "focal {focal}");
    eprintln!(
        "rotation {:?}° centre {:?} (size {size:.3}) reprojection {:.3} px, {} points, {:.2} s",
        comparison.rotation_error_deg,
        comparison.centre_error,
        stats.mean_reprojection_error_px,
        stats.points,
        stats.wall_seconds
    );
}

#[test]
fn raw_matches_without_geometries_still_map_with_a_warning() {
    let spec = Spec {
        num_cameras: 20,
        num_points: 300,
        seed: 8,
        geometries: false,
        ..Spec::default()
    };
    let (scene, result) = map(&spec);
    let result = result.unwrap();
    assert_eq!(result.stats.registered_images, 20);
    assert!(
        result
            .stats
            .warnings
            .iter()
            .any(|w| w.contains("no two-view geometries")),
        "{:?}",
        result.stats.warnings
    );
    // A smaller scene than the ring test (20 images, 300 points): its noise-limited error is
    // larger (0.11° max measured), so the bound here is 0.2°; the ring test holds the 0.1° one.
    assert_rotations_within(&scene, &result, 0.2);
}

#[test]
fn disconnected_view_graph_registers_the_largest_component() {
    // Images 0..12 and 12..20 share no pair.
    let spec = Spec {
        num_cameras: 20,
        num_points: 300,
        seed: 9,
        paired: |a, b, _| (a < 12) == (b < 12) && b - a <= 3,
        ..Spec::default()
    };
    let (_, result) = map(&spec);
    let result = result.unwrap();
    let names: Vec<usize> = result
        .model
        .images
        .values()
        .map(|im| im.name[..3].parse().unwrap())
        .collect();
    assert_eq!(names, (0..12).collect::<Vec<_>>());
    assert!(
        result
            .stats
            .warnings
            .iter()
            .any(|w| w.contains("8 matched images are not registered")),
        "{:?}",
        result.stats.warnings
    );
}

#[test]
fn a_planar_or_panoramic_bridge_is_not_trusted() {
    // Two clusters (0..12 and 12..20) joined only by the pair (11, 12), which COLMAP would have
    // called PLANAR_OR_PANORAMIC. Its essential-matrix pose is ambiguous (on nerf-chair such a
    // pair was 32° off) and no cycle can check it, so the global stages keep the larger cluster
    // only; the same pair stored as CALIBRATED, or inside a cluster, is used. The other cluster
    // then joins by absolute pose against the points its matches see, which needs no relative
    // pose.
    let spec = Spec {
        num_cameras: 20,
        num_points: 300,
        seed: 12,
        paired: |a, b, _| ((a < 12) == (b < 12) && b - a <= 3) || (a, b) == (11, 12),
        ambiguous: |a, b| (a, b) == (11, 12) || (a, b) == (2, 3),
        ..Spec::default()
    };
    // The global stages (the incremental fallback would start elsewhere: they keep 12 of 20).
    let global = SfmOptions {
        incremental: glomesh::sfm::incremental::IncrementalOptions {
            enabled: false,
            ..Default::default()
        },
        ..SfmOptions::default()
    };
    let (scene, result) = map_with(&spec, &global);
    let result = result.unwrap();
    let names: Vec<usize> = result
        .model
        .images
        .values()
        .map(|im| im.name[..3].parse().unwrap())
        .collect();
    assert_eq!(names, (0..20).collect::<Vec<_>>());
    assert_eq!(result.stats.registration.registered, 8);
    assert_eq!(
        result
            .stats
            .rejected_pairs
            .get("view graph: planar or panoramic pair on no cycle"),
        Some(&1),
        "{:?}",
        result.stats.rejected_pairs
    );
    assert_rotations_within(&scene, &result, 0.2);

    // With the rule off, the bridge joins both clusters (here its pose is right: the synthetic
    // scene is not planar).
    let options = SfmOptions {
        drop_ambiguous_bridges: false,
        ..global
    };
    let (_, result) = map_with(&spec, &options);
    assert_eq!(result.unwrap().stats.registered_images, 20);
}

#[test]
fn empty_view_graph_is_a_clear_error() {
    // No pair matched at all.
    let spec = Spec {
        num_cameras: 5,
        num_points: 100,
        paired: |_, _, _| false,
        ..Spec::default()
    };
    let (_, result) = map(&spec);
    let error = result.unwrap_err();
    assert!(matches!(error, SfmError::EmptyViewGraph { loaded: 0, .. }));
    let message = error.to_string();
    assert!(
        message.contains("database.db") && message.contains("view graph is empty"),
        "{message}"
    );

    // Pairs whose matches are all random: every pair fails relative-pose estimation.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("database.db");
    let mut writer = DatabaseWriter::create(&path).unwrap();
    let camera = Camera::new(
        CameraId(1),
        CameraModel::SimplePinhole,
        WIDTH,
        HEIGHT,
        vec![FOCAL, 320.0, 240.0],
    )
    .unwrap();
    writer
        .add_camera(&DbCamera {
            camera,
            prior_focal_length: true,
        })
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 1..=3u32 {
        writer
            .add_image(&DbImage::new(ImageId(k), format!("{k}.png"), CameraId(1)))
            .unwrap();
        let xy: Vec<[f32; 2]> = (0..200)
            .map(|_| [rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0)])
            .collect();
        writer
            .add_keypoints(ImageId(k), &Keypoints::from_xy(&xy))
            .unwrap();
    }
    for (a, b) in [(1, 2), (2, 3), (1, 3)] {
        let matches: Vec<[u32; 2]> = (0..200).map(|k| [k, (k * 37 + 11) % 200]).collect();
        writer
            .add_two_view_geometry(&TwoViewGeometry {
                image_id1: ImageId(a),
                image_id2: ImageId(b),
                config: TwoViewConfig::Calibrated,
                inlier_matches: matches,
                f: None,
                e: None,
                h: None,
                qvec: None,
                tvec: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    let database = ColmapDatabase::open(&path).unwrap();
    let error = run_global_sfm(&database, &SfmOptions::default(), Progress::Hidden).unwrap_err();
    let message = error.to_string();
    assert!(
        matches!(error, SfmError::EmptyViewGraph { loaded: 3, .. })
            && message.contains("relative pose"),
        "{message}"
    );
}

#[test]
fn pure_rotation_is_an_error_not_a_panic() {
    // All cameras at one centre, turning: no parallax, so no point survives the angle filter.
    let spec = Spec {
        num_cameras: 12,
        num_points: 300,
        seed: 10,
        centre: |_, _, _| Vector3::new(0.0, 0.0, -7.0),
        paired: |a, b, _| b - a <= 3,
        ..Spec::default()
    };
    let (_, result) = map(&spec);
    match result {
        Err(error) => {
            let message = error.to_string();
            assert!(message.contains("database.db"), "{message}");
            eprintln!("pure rotation: {message}");
        }
        Ok(result) => panic!(
            "a pure rotation gave a model: {} images, {} points",
            result.stats.registered_images, result.stats.points
        ),
    }
}

#[test]
fn missing_focal_prior_still_runs() {
    // COLMAP's guess 1.2·max(w, h) = 768 px instead of the true 600 px.
    let spec = Spec {
        num_cameras: 20,
        num_points: 300,
        seed: 11,
        db_focal: 1.2 * WIDTH as f64,
        prior_focal_length: false,
        ..Spec::default()
    };
    let (_, result) = map(&spec);
    let result = result.unwrap();
    assert!(result
        .stats
        .warnings
        .iter()
        .any(|w| w.contains("no focal-length prior")));
    let focal = result.model.cameras.values().next().unwrap().params[0];
    eprintln!(
        "no prior: {} images, focal {focal:.1} px (true {FOCAL}), {:.3} px error",
        result.stats.registered_images, result.stats.mean_reprojection_error_px
    );
    assert!(result.stats.registered_images >= 10);
    // Bundle adjustment pulls the focal most of the way back from the guess.
    assert!(
        (focal - FOCAL).abs() < 0.25 * (1.2 * WIDTH as f64 - FOCAL),
        "focal {focal}"
    );
}

/// An object-centric capture without a focal prior: every optical axis through the object's
/// centre (the configuration in which F does not determine the focal), the start COLMAP's guess
/// 1.2·max(w, h) = 768 px for a true 450 px (70% off).
fn object_ring() -> Spec {
    Spec {
        num_cameras: 30,
        num_points: 800,
        seed: 21,
        db_focal: 1.2 * WIDTH as f64,
        prior_focal_length: false,
        target: |_, _| Vector3::zeros(),
        fundamental: true,
        ..Spec::default()
    }
}

#[test]
fn object_centric_ring_without_a_focal_prior_recovers_the_focal_and_keeps_its_scale() {
    let spec = object_ring();
    let (scene, result) = map(&spec);
    let result = result.unwrap();
    let stats = &result.stats;
    let focal = result.model.cameras.values().next().unwrap().params[0];
    eprintln!(
        "object ring: {} of {} images, focal {focal:.2} px (true {FOCAL}), runs {:?}, {:.3} px, \
         health {:?}",
        stats.registered_images,
        spec.num_cameras,
        stats.focal_runs,
        stats.mean_reprojection_error_px,
        stats.health
    );
    assert_eq!(stats.registered_images, spec.num_cameras);
    assert!((focal / FOCAL - 1.0).abs() < 0.02, "focal {focal}");
    assert_rotations_within(&scene, &result, 0.5);
    // No collapse: COLMAP's normalization (10–90% box of the centres, diagonal 10) puts a ring of
    // radius 5 at a spread of ≈ 2.5–3.5 units.
    let spread = extent(&estimated_poses(&result));
    assert!((1.0..10.0).contains(&spread), "camera spread {spread}");
    // Every bundle adjustment kept the scale.
    assert!(!stats.bundle_adjustment_camera_spreads.is_empty());
    for [before, after] in &stats.bundle_adjustment_camera_spreads {
        assert!(
            ((after - before) / before).abs() < 1e-9,
            "spread {before} -> {after}"
        );
    }
}

#[test]
fn an_image_whose_pairs_are_all_too_weak_is_added_by_absolute_pose() {
    // Image 0 keeps 12 true matches per pair (+ 3 outliers): below the 15 inliers a relative
    // pose needs, so the global stages never see it; its 12 pairs together still give enough 2D–3D
    // correspondences with the model's points.
    let spec = Spec {
        paired: |a, b, n| ring_neighbours(a, b, n) || (a == 0 && (b <= 6 || b >= n - 6)),
        match_cap: |a, _| if a == 0 { 12 } else { usize::MAX },
        ..Spec::default()
    };
    let (scene, result) = map(&spec);
    let result = result.unwrap();
    let stats = &result.stats;
    eprintln!("weak image: {:?}", stats.registration);
    assert!(stats
        .rejected_pairs
        .get("relative pose: too few inliers")
        .is_some_and(|&n| n >= 12));
    assert_eq!(stats.registered_images, spec.num_cameras);
    assert!(
        stats.registration.registered >= 1,
        "{:?}",
        stats.registration
    );
    assert!(result.model.images.values().any(|i| i.name == "000.png"));
    assert_rotations_within(&scene, &result, 0.5);

    // Without the step, the image is lost.
    let options = SfmOptions {
        registration: glomesh::sfm::registration::RegistrationOptions {
            enabled: false,
            ..Default::default()
        },
        ..SfmOptions::default()
    };
    let (_, without) = map_with(&spec, &options);
    assert_eq!(
        without.unwrap().stats.registered_images,
        spec.num_cameras - 1
    );
}

#[test]
fn the_incremental_mapper_recovers_the_ring_from_a_seed_pair() {
    let spec = Spec::default();
    let mut options = SfmOptions::default();
    options.incremental.always = true;
    let (scene, result) = map_with(&spec, &options);
    let result = result.unwrap();
    let stats = &result.stats;
    eprintln!("incremental: {:?}", stats.registration);
    assert!(stats.incremental);
    assert_eq!(stats.registered_images, spec.num_cameras);
    assert_eq!(stats.registration.registered, spec.num_cameras - 2);
    assert_rotations_within(&scene, &result, 0.5);
    assert!(pure_fraction(&scene, &result) > 0.97);
}
