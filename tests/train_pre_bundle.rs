//! The Ceres bundle adjustment a joint run starts with (`train::pre_bundle`), on a synthetic
//! object-centric scene: a ring of cameras around a point cloud, 0.3 px keypoint noise, 5% of the
//! observations displaced 20–40 px, every pose but the first perturbed by 1–2° and 2% of the
//! ring, the points by 2%.
mod support;
use support::{gaussian, look_at};

use glomesh::camera::{Camera, CameraModel};
use glomesh::eval::{compare_poses, PoseMetricsOptions};
use glomesh::geometry::{centre, rms_spread};
use glomesh::ids::{CameraId, ImageId, Point3DId};
use glomesh::io::colmap_model::{Image, Point2D, Point3D, SparseModel};
use glomesh::train::pre_bundle::{bundle_adjust_model, PreBundleError, PreBundleOptions};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NUM_CAMERAS: usize = 16;
const NUM_POINTS: usize = 400;
const RADIUS: f64 = 6.0;

struct Scene {
    truth: Vec<(String, Isometry3<f64>)>,
    model: SparseModel,
    /// (image id, keypoint index) of every displaced observation.
    displaced: Vec<(ImageId, u32)>,
    observations: usize,
}

fn scene(seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let camera = Camera::new(
        CameraId(1),
        CameraModel::Pinhole,
        640,
        480,
        vec![500.0, 500.0, 320.0, 240.0],
    )
    .unwrap();
    let points: Vec<Vector3<f64>> = (0..NUM_POINTS)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-1.5..1.5)))
        .collect();
    let mut model = SparseModel::default();
    model.cameras.insert(CameraId(1), camera.clone());
    let mut truth = Vec::new();
    let mut displaced = Vec::new();
    let mut tracks: Vec<Vec<(ImageId, u32)>> = vec![Vec::new(); NUM_POINTS];
    for k in 0..NUM_CAMERAS {
        let angle = std::f64::consts::TAU * k as f64 / NUM_CAMERAS as f64;
        let height = 1.5 * (3.0 * angle).sin();
        let position = Vector3::new(RADIUS * angle.cos(), height, RADIUS * angle.sin());
        let pose = look_at(position, Vector3::zeros());
        let id = ImageId(k as u32 + 1);
        let name = format!("{k:02}.png");
        truth.push((name.clone(), pose));
        let mut points2d = Vec::new();
        for (p, x) in points.iter().enumerate() {
            let Some(pixel) = camera.project((pose * Point3::from(*x)).coords) else {
                continue;
            };
            let mut xy = pixel + Vector2::new(0.3 * gaussian(&mut rng), 0.3 * gaussian(&mut rng));
            if rng.gen_bool(0.05) {
                let (r, a) = (
                    rng.gen_range(20.0..40.0),
                    rng.gen_range(0.0..std::f64::consts::TAU),
                );
                xy += Vector2::new(r * f64::cos(a), r * f64::sin(a));
                displaced.push((id, points2d.len() as u32));
            }
            tracks[p].push((id, points2d.len() as u32));
            points2d.push(Point2D {
                xy,
                point3d_id: Some(Point3DId(p as u64 + 1)),
            });
        }
        let cam_from_world = if k == 0 {
            pose
        } else {
            let axis = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
            let angle = rng.gen_range(1.0f64..2.0).to_radians();
            let rotation = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
            let shift = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
            let c = centre(&pose).coords + shift.normalize() * 0.02 * RADIUS;
            let r = rotation * pose.rotation;
            Isometry3::from_parts(Translation3::from(-(r * c)), r)
        };
        model.images.insert(
            id,
            Image {
                id,
                camera_id: CameraId(1),
                name,
                cam_from_world,
                points2d,
            },
        );
    }
    let observations = tracks.iter().map(Vec::len).sum();
    for (p, (x, track)) in points.iter().zip(tracks).enumerate() {
        let noise = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
        model.points.insert(
            Point3DId(p as u64 + 1),
            Point3D {
                xyz: x + noise * 0.02,
                rgb: [128; 3],
                error: -1.0,
                track,
            },
        );
    }
    Scene {
        truth,
        model,
        displaced,
        observations,
    }
}

fn spread(model: &SparseModel) -> f64 {
    let c: Vec<_> = model
        .images
        .values()
        .map(|i| centre(&i.cam_from_world))
        .collect();
    rms_spread(&c)
}

#[test]
fn recovers_poses_drops_displaced_observations_and_keeps_the_gauge() {
    let Scene {
        truth,
        mut model,
        displaced,
        observations,
    } = scene(7);
    let options = PreBundleOptions::default();
    let start =
        compare_poses(&truth, &model.named_poses(), &PoseMetricsOptions::default()).unwrap();
    assert!(start.rotation_error_deg.mean > 1.0, "{start:?}");
    let (first_before, spread_before) = (model.images[&ImageId(1)].cam_from_world, spread(&model));

    let report = bundle_adjust_model(&mut model, &options).unwrap();

    let end = compare_poses(&truth, &model.named_poses(), &PoseMetricsOptions::default()).unwrap();
    assert!(
        end.rotation_error_deg.mean < 0.04 && end.rotation_error_deg.max < 0.1,
        "rotation error {:?}",
        end.rotation_error_deg
    );
    assert!(end.ate < 1e-3 * RADIUS, "ATE {}", end.ate);
    assert_eq!(model.images[&ImageId(1)].cam_from_world, first_before);
    assert!(
        (spread(&model) / spread_before - 1.0).abs() < 1e-9,
        "scale not restored: {} vs {spread_before}",
        spread(&model)
    );
    // Every displaced observation is gone, almost no clean one.
    let kept: std::collections::HashSet<(ImageId, u32)> = model
        .points
        .values()
        .flat_map(|p| p.track.iter().copied())
        .collect();
    assert!(displaced.len() > 100, "{}", displaced.len());
    assert!(displaced.iter().all(|o| !kept.contains(o)));
    let dropped: usize = report.rounds.iter().map(|r| r.dropped).sum();
    assert!(dropped >= displaced.len());
    assert!(
        dropped - displaced.len() < observations / 100,
        "{dropped} dropped, {} displaced",
        displaced.len()
    );
    assert!(report.rounds.len() >= 2 && report.rounds[0].dropped > 0);
    // Tracks and keypoint links agree, and every track keeps two observations.
    let mut links = 0;
    for image in model.images.values() {
        for (index, keypoint) in image.points2d.iter().enumerate() {
            if let Some(id) = keypoint.point3d_id {
                links += 1;
                assert!(model.points[&id].track.contains(&(image.id, index as u32)));
            }
        }
    }
    assert_eq!(links, kept.len());
    assert!(model.points.values().all(|p| p.track.len() >= 2));
    assert_eq!(
        model.points.len() + report.points_removed,
        NUM_POINTS,
        "removed points are counted"
    );
}

#[test]
fn zero_rounds_leave_the_model_as_it_is() {
    let Scene { mut model, .. } = scene(3);
    let before = model.clone();
    let options = PreBundleOptions {
        rounds: 0,
        ..Default::default()
    };
    let report = bundle_adjust_model(&mut model, &options).unwrap();
    assert!(report.rounds.is_empty());
    assert_eq!(model, before);
}

#[test]
fn missing_images_cameras_or_keypoints_are_errors() {
    let Scene { model, .. } = scene(5);
    let mut missing_image = model.clone();
    let point = missing_image.points.values_mut().next().unwrap();
    point.track.push((ImageId(999), 0));
    let before = missing_image.clone();
    let error = bundle_adjust_model(&mut missing_image, &PreBundleOptions::default()).unwrap_err();
    assert!(matches!(
        error,
        PreBundleError::MissingImage {
            image: ImageId(999),
            ..
        }
    ));
    assert!(error.to_string().contains("999"), "{error}");
    assert_eq!(missing_image, before, "nothing changed on error");

    let mut missing_camera = model.clone();
    missing_camera
        .images
        .get_mut(&ImageId(3))
        .unwrap()
        .camera_id = CameraId(9);
    let error = bundle_adjust_model(&mut missing_camera, &PreBundleOptions::default()).unwrap_err();
    assert!(
        matches!(
            error,
            PreBundleError::MissingCamera {
                camera: CameraId(9),
                ..
            }
        ),
        "{error}"
    );

    let mut missing_keypoint = model;
    let point = missing_keypoint.points.values_mut().next().unwrap();
    point.track.push((ImageId(2), 100_000));
    let error =
        bundle_adjust_model(&mut missing_keypoint, &PreBundleOptions::default()).unwrap_err();
    assert!(
        matches!(
            error,
            PreBundleError::MissingKeypoint { index: 100_000, .. }
        ),
        "{error}"
    );
}
