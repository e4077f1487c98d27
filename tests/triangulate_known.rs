//! `triangulate_known_poses` (COLMAP's `point_triangulator`) on a synthetic COLMAP database: a
//! ring of cameras around a point cloud, exact or noisy keypoints, outlier matches mixed into the
//! verified inliers; the model holds the true poses under other image ids than the database (the
//! two are matched by name). The scene writer follows tests/sfm_synthetic.rs (test files share no
//! module), reduced to what triangulation needs.
mod support;
use support::{gaussian, look_at, verified_pair};

use std::path::Path;

use glomesh::camera::{Camera, CameraModel};
use glomesh::ids::{CameraId, ImageId};
use glomesh::io::colmap_db::{
    ColmapDatabase, DatabaseWriter, DbCamera, DbImage, Keypoints, TwoViewConfig,
};
use glomesh::io::colmap_model::{read_model, Image, SparseModel};
use glomesh::sfm::triangulate_known::{
    triangulate_known_poses, write_triangulated, TriangulateError, TriangulateOptions,
};
use nalgebra::{Point3, Vector2, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WIDTH: u64 = 640;
const HEIGHT: u64 = 480;
const NUM_CAMERAS: usize = 12;
const NUM_POINTS: usize = 300;

fn camera() -> Camera {
    Camera::new(
        CameraId(1),
        CameraModel::Pinhole,
        WIDTH,
        HEIGHT,
        vec![450.0, 450.0, 320.0, 240.0],
    )
    .unwrap()
}

struct Scene {
    points: Vec<Vector3<f64>>,
    /// The model: true poses, image ids 101.. (the database uses 1..), no points.
    model: SparseModel,
    /// Per database image: the true point index of each keypoint (None: distractor feature).
    keypoint_point: Vec<Vec<Option<usize>>>,
    /// Per database image: whether each keypoint was displaced (a mislocated feature).
    displaced: Vec<Vec<bool>>,
}

/// Writes a database of `NUM_CAMERAS` images on a ring, each matched with its three neighbours
/// on either side; keypoints carry `noise_px` (σ) Gaussian noise, `displaced_fraction` of them
/// are moved 15–40 px (mislocated features: consistent tracks, wrong positions), and each pair's
/// inliers get `wrong_matches` matches between random keypoints (which merge tracks that then
/// hold two far-apart features of one image).
fn write_scene(
    path: &Path,
    noise_px: f64,
    displaced_fraction: f64,
    wrong_matches: usize,
    seed: u64,
) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let camera = camera();
    let points: Vec<Vector3<f64>> = (0..NUM_POINTS)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-2.0..2.0)))
        .collect();
    let mut writer = DatabaseWriter::create(path).unwrap();
    writer
        .add_camera(&DbCamera {
            camera: camera.clone(),
            prior_focal_length: true,
        })
        .unwrap();
    let mut model = SparseModel::default();
    model.cameras.insert(CameraId(1), camera.clone());
    let mut keypoint_of: Vec<std::collections::HashMap<usize, u32>> = Vec::new();
    let mut keypoint_point = Vec::new();
    let mut displaced = Vec::new();
    for k in 0..NUM_CAMERAS {
        let angle = std::f64::consts::TAU * k as f64 / NUM_CAMERAS as f64;
        let centre = Vector3::new(
            7.0 * angle.cos(),
            rng.gen_range(-1.0..1.0),
            7.0 * angle.sin(),
        );
        let pose = look_at(centre, Vector3::zeros());
        let mut entries: Vec<(Option<usize>, Vector2<f64>, bool)> = Vec::new();
        for (p, x) in points.iter().enumerate() {
            let Some(pixel) = camera.project((pose * Point3::from(*x)).coords) else {
                continue;
            };
            let mut noisy = pixel + noise_px * Vector2::new(gaussian(&mut rng), gaussian(&mut rng));
            let moved = rng.gen_bool(displaced_fraction);
            if moved {
                let angle = rng.gen_range(0.0..std::f64::consts::TAU);
                noisy += rng.gen_range(15.0..40.0) * Vector2::new(angle.cos(), angle.sin());
            }
            if noisy.x > 0.0 && noisy.y > 0.0 && noisy.x < WIDTH as f64 && noisy.y < HEIGHT as f64 {
                entries.push((Some(p), noisy, moved));
            }
        }
        for _ in 0..entries.len() / 10 {
            let xy = Vector2::new(
                rng.gen_range(0.0..WIDTH as f64),
                rng.gen_range(0.0..HEIGHT as f64),
            );
            entries.push((None, xy, false));
        }
        entries.shuffle(&mut rng);
        let xy: Vec<[f32; 2]> = entries
            .iter()
            .map(|(_, v, _)| [v.x as f32, v.y as f32])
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
                .filter_map(|(kp, (p, _, _))| p.map(|p| (p, kp as u32)))
                .collect(),
        );
        keypoint_point.push(entries.iter().map(|(p, _, _)| *p).collect::<Vec<_>>());
        displaced.push(entries.iter().map(|(_, _, d)| *d).collect::<Vec<_>>());
        let model_id = ImageId(101 + (NUM_CAMERAS - 1 - k) as u32);
        model.images.insert(
            model_id,
            Image {
                id: model_id,
                camera_id: CameraId(1),
                name,
                cam_from_world: pose,
                points2d: Vec::new(),
            },
        );
    }
    for a in 0..NUM_CAMERAS {
        for b in a + 1..NUM_CAMERAS {
            let d = b - a;
            if d > 3 && NUM_CAMERAS - d > 3 {
                continue;
            }
            let mut matches: Vec<[u32; 2]> = keypoint_of[a]
                .iter()
                .filter_map(|(p, &ka)| keypoint_of[b].get(p).map(|&kb| [ka, kb]))
                .collect();
            matches.sort_unstable();
            let (na, nb) = (
                keypoint_point[a].len() as u32,
                keypoint_point[b].len() as u32,
            );
            for _ in 0..wrong_matches {
                matches.push([rng.gen_range(0..na), rng.gen_range(0..nb)]);
            }
            let (ia, ib) = (ImageId(a as u32 + 1), ImageId(b as u32 + 1));
            writer.add_matches(ia, ib, &matches).unwrap();
            writer
                .add_two_view_geometry(&verified_pair(ia, ib, TwoViewConfig::Calibrated, matches))
                .unwrap();
        }
    }
    writer.finish().unwrap();
    Scene {
        points,
        model,
        keypoint_point,
        displaced,
    }
}

/// Per output point: the true point its observations share, if they all agree.
fn true_point(scene: &Scene, model: &SparseModel, track: &[(ImageId, u32)]) -> Option<usize> {
    let mut truth = None;
    for &(image_id, k) in track {
        let name = &model.images[&image_id].name;
        let db_index: usize = name.trim_end_matches(".png").parse().unwrap();
        let p = scene.keypoint_point[db_index][k as usize]?;
        if truth.is_some_and(|t| t != p) {
            return None;
        }
        truth = Some(p);
    }
    truth
}

#[test]
fn exact_poses_and_keypoints_give_the_true_points_and_keep_every_track() {
    let dir = tempfile::tempdir().unwrap();
    let db_path = dir.path().join("database.db");
    let scene = write_scene(&db_path, 0.0, 0.0, 0, 1);
    let database = ColmapDatabase::open(&db_path).unwrap();
    let result =
        triangulate_known_poses(&database, &scene.model, &TriangulateOptions::default()).unwrap();
    let stats = &result.stats;
    assert_eq!(stats.tracks.inconsistent, 0, "{stats:?}");
    assert_eq!(result.model.points.len(), stats.tracks.kept, "{stats:?}");
    assert_eq!(
        stats.dropped_reprojection + stats.dropped_small_angle + stats.dropped_degenerate,
        0
    );
    assert_eq!(stats.dropped_observations, 0);
    // Every true point seen by two or more images is a track (keypoints are f32: ~1e-5 px).
    assert!(stats.points > NUM_POINTS * 9 / 10, "{stats:?}");
    assert!(stats.mean_reprojection_error_px < 1e-3, "{stats:?}");
    for point in result.model.points.values() {
        let p = true_point(&scene, &result.model, &point.track).expect("a pure track");
        let error = (point.xyz - scene.points[p]).norm();
        assert!(error < 1e-4, "point {p}: {error}");
        // Tracks name model image ids and point back at the observing Point2D.
        for &(image_id, k) in &point.track {
            let image = &result.model.images[&image_id];
            assert!(image.id.0 > 100);
            assert!(image.points2d[k as usize].point3d_id.is_some());
        }
    }
    // Poses and cameras are the model's, untouched.
    for (id, image) in &scene.model.images {
        assert_eq!(result.model.images[id].cam_from_world, image.cam_from_world);
    }
    assert_eq!(result.model.cameras, scene.model.cameras);

    // Written and read back, with the text twin.
    let out = dir.path().join("tri");
    let paths = write_triangulated(&out, &result.model, true).unwrap();
    let back = read_model(&out).unwrap();
    assert_eq!(back.points.len(), result.model.points.len());
    assert_eq!(back.num_observations(), result.model.num_observations());
    let text = read_model(paths.text_model.unwrap()).unwrap();
    assert_eq!(text.points.len(), result.model.points.len());
}

#[test]
fn noise_and_outlier_matches_are_filtered() {
    let dir = tempfile::tempdir().unwrap();
    let db_path = dir.path().join("database.db");
    let scene = write_scene(&db_path, 0.5, 0.05, 1, 2);
    let database = ColmapDatabase::open(&db_path).unwrap();
    let options = TriangulateOptions::default();
    let result = triangulate_known_poses(&database, &scene.model, &options).unwrap();
    let stats = &result.stats;
    eprintln!("{stats}");
    // Wrong matches make tracks inconsistent; mislocated features are dropped by reprojection.
    assert!(stats.tracks.inconsistent > 0, "{stats:?}");
    assert!(stats.dropped_observations > 0, "{stats:?}");
    assert!(stats.points > NUM_POINTS / 2, "{stats:?}");
    assert!(stats.mean_reprojection_error_px < 1.0, "{stats:?}");
    let db_index = |image_id: &ImageId| -> usize {
        let name = &result.model.images[image_id].name;
        name.trim_end_matches(".png").parse().unwrap()
    };
    let camera = &result.model.cameras[&CameraId(1)];
    let (mut kept_displaced, mut kept) = (0, 0);
    for point in result.model.points.values() {
        for &(image_id, k) in &point.track {
            let image = &result.model.images[&image_id];
            let projected = camera
                .project((image.cam_from_world * Point3::from(point.xyz)).coords)
                .unwrap();
            let error = (projected - image.points2d[k as usize].xy).norm();
            assert!(error <= options.max_reprojection_error_px, "{error}");
            kept += 1;
            kept_displaced += usize::from(scene.displaced[db_index(&image_id)][k as usize]);
        }
        let p = true_point(&scene, &result.model, &point.track).expect("a pure track");
        let error = (point.xyz - scene.points[p]).norm();
        assert!(error < 0.05, "point {p}: {error}");
    }
    // Displaced features (5% of them, 15–40 px off) are gone, save one whose worst-first removal
    // left it as one of only two views.
    assert!(
        kept_displaced * 200 < kept,
        "{kept_displaced} of {kept} kept observations are displaced"
    );

    // A threshold tighter than the noise drops more.
    let strict = TriangulateOptions {
        max_reprojection_error_px: 0.5,
        ..Default::default()
    };
    let tight = triangulate_known_poses(&database, &scene.model, &strict).unwrap();
    assert!(tight.stats.observations < stats.observations);
    assert!(
        tight.stats.dropped_observations > stats.dropped_observations,
        "{:?}",
        tight.stats
    );
}

#[test]
fn a_model_image_missing_from_the_database_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let db_path = dir.path().join("database.db");
    let mut scene = write_scene(&db_path, 0.0, 0.0, 0, 3);
    let database = ColmapDatabase::open(&db_path).unwrap();
    let mut extra = scene.model.images[&ImageId(101)].clone();
    extra.id = ImageId(500);
    extra.name = "missing.png".into();
    scene.model.images.insert(extra.id, extra);
    let error = triangulate_known_poses(&database, &scene.model, &TriangulateOptions::default())
        .unwrap_err();
    assert!(
        matches!(&error, TriangulateError::MissingImage { name, .. } if name == "missing.png"),
        "{error}"
    );
    assert!(error.to_string().contains("missing.png"), "{error}");

    // Database images outside the model are ignored.
    scene.model.images.retain(|id, _| id.0 > 104 && id.0 < 500);
    let result =
        triangulate_known_poses(&database, &scene.model, &TriangulateOptions::default()).unwrap();
    assert_eq!(result.stats.ignored_database_images, 4);
    assert_eq!(result.model.images.len(), NUM_CAMERAS - 4);
}

#[test]
fn an_empty_database_or_a_camera_size_mismatch_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.db");
    DatabaseWriter::create(&empty).unwrap().finish().unwrap();
    let scene = write_scene(&dir.path().join("database.db"), 0.0, 0.0, 0, 4);
    let database = ColmapDatabase::open(&empty).unwrap();
    let error = triangulate_known_poses(&database, &scene.model, &TriangulateOptions::default())
        .unwrap_err();
    assert!(
        matches!(error, TriangulateError::EmptyDatabase { .. }),
        "{error}"
    );
    assert!(error.to_string().contains("no images"), "{error}");

    // The model's camera at twice the database's size: keypoints would be in the wrong frame.
    let mut model = scene.model.clone();
    for camera in model.cameras.values_mut() {
        camera.width *= 2;
        camera.height *= 2;
    }
    let database = ColmapDatabase::open(dir.path().join("database.db")).unwrap();
    let error =
        triangulate_known_poses(&database, &model, &TriangulateOptions::default()).unwrap_err();
    assert!(
        matches!(error, TriangulateError::SizeMismatch { .. }),
        "{error}"
    );
}
