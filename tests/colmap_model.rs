//! Sparse models against the real COLMAP 3.8 fixture (fixtures/lund-mini).

use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::camera::{Camera, CameraModel};
use glomesh::geometry::{pose_from_qvec_tvec, qvec};
use glomesh::ids::{CameraId, ImageId, Point3DId};
use glomesh::io::colmap_model::{
    read_model, read_model_as, write_model, Image, ModelFormat, Point2D, Point3D, SparseModel,
};
use nalgebra::{Isometry3, Translation3, Vector2, Vector3};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn bin_dir() -> PathBuf {
    fixture().join("sparse/0")
}

fn txt_dir() -> PathBuf {
    fixture().join("sparse_txt")
}

const FILES: [&str; 3] = ["cameras", "images", "points3D"];

fn colmap_available() -> bool {
    Command::new("colmap").arg("help").output().is_ok()
}

#[test]
fn bin_and_txt_hold_the_same_model() {
    let bin = read_model(bin_dir()).unwrap();
    let txt = read_model(txt_dir()).unwrap();
    assert_eq!(bin.cameras.len(), 1);
    assert_eq!(bin.images.len(), 12);
    assert_eq!(bin.points.len(), 382);
    assert_eq!(bin.num_observations(), 1319);
    assert_eq!(bin.cameras, txt.cameras);
    assert_eq!(bin.points, txt.points);
    // COLMAP writes hash-map order, which model_converter's reload reshuffles.
    assert_ne!(bin.order.images, txt.order.images);
    for (id, b) in &bin.images {
        let t = &txt.images[id];
        assert_eq!((b.id, b.camera_id, &b.name), (t.id, t.camera_id, &t.name));
        assert_eq!(b.points2d, t.points2d);
        assert_eq!(b.cam_from_world.translation, t.cam_from_world.translation);
        // The text writer renormalizes the quaternion: equal up to the last bits.
        let (qb, qt) = (qvec(&b.cam_from_world), qvec(&t.cam_from_world));
        for k in 0..4 {
            assert!(
                (qb[k] - qt[k]).abs() < 1e-15,
                "image {id}: {qb:?} vs {qt:?}"
            );
        }
    }
}

/// Values checked by splitting COLMAP's TXT by hand, independent of our text reader.
#[test]
fn bin_reader_agrees_with_colmap_txt_by_plain_parsing() {
    let model = read_model_as(&bin_dir(), ModelFormat::Binary).unwrap();
    let cameras = std::fs::read_to_string(txt_dir().join("cameras.txt")).unwrap();
    let line = cameras.lines().find(|l| !l.starts_with('#')).unwrap();
    let f: Vec<&str> = line.split(' ').collect();
    let camera = &model.cameras[&CameraId(f[0].parse().unwrap())];
    assert_eq!(camera.model.name(), f[1]);
    assert_eq!(camera.width.to_string(), f[2]);
    assert_eq!(camera.height.to_string(), f[3]);
    let params: Vec<f64> = f[4..].iter().map(|p| p.parse().unwrap()).collect();
    assert_eq!(camera.params, params);

    let points = std::fs::read_to_string(txt_dir().join("points3D.txt")).unwrap();
    let header = points.lines().nth(2).unwrap();
    assert!(header.starts_with("# Number of points: 382, mean track length: "));
    let mut n = 0;
    for line in points.lines().filter(|l| !l.starts_with('#')) {
        let f: Vec<&str> = line.split(' ').collect();
        let point = &model.points[&Point3DId(f[0].parse().unwrap())];
        let xyz: Vec<f64> = f[1..4].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(point.xyz.as_slice(), &xyz[..]);
        let rgb: Vec<u8> = f[4..7].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(&point.rgb[..], &rgb[..]);
        assert_eq!(point.error, f[7].parse::<f64>().unwrap());
        assert_eq!(point.track.len() * 2, f.len() - 8);
        n += 1;
    }
    assert_eq!(n, model.points.len());

    let images = std::fs::read_to_string(txt_dir().join("images.txt")).unwrap();
    let records: Vec<&str> = images.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(records.len(), 2 * model.images.len());
    for pair in records.chunks(2) {
        let f: Vec<&str> = pair[0].split(' ').collect();
        let image = &model.images[&ImageId(f[0].parse().unwrap())];
        assert_eq!(image.name, f[9]);
        let t: Vec<f64> = f[5..8].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(image.cam_from_world.translation.vector.as_slice(), &t[..]);
        let p: Vec<&str> = pair[1].split(' ').collect();
        assert_eq!(p.len(), 3 * image.points2d.len());
        let observed = p.chunks(3).filter(|c| c[2] != "-1").count();
        assert_eq!(observed, image.num_observations());
        assert_eq!(image.points2d[0].xy.x, p[0].parse::<f64>().unwrap());
    }
}

#[test]
fn binary_round_trip_is_byte_identical() {
    let model = read_model(bin_dir()).unwrap();
    let out = tempfile::tempdir().unwrap();
    write_model(out.path(), &model, ModelFormat::Binary).unwrap();
    for name in FILES {
        let file = format!("{name}.bin");
        let ours = std::fs::read(out.path().join(&file)).unwrap();
        let colmap = std::fs::read(bin_dir().join(&file)).unwrap();
        assert!(ours == colmap, "{file} differs");
    }
}

#[test]
fn text_round_trip_is_byte_identical() {
    let model = read_model(txt_dir()).unwrap();
    let out = tempfile::tempdir().unwrap();
    write_model(out.path(), &model, ModelFormat::Text).unwrap();
    for name in FILES {
        let file = format!("{name}.txt");
        let ours = std::fs::read_to_string(out.path().join(&file)).unwrap();
        let colmap = std::fs::read_to_string(txt_dir().join(&file)).unwrap();
        assert!(ours == colmap, "{file} differs");
    }
}

/// Our text writer on the binary model gives what `colmap model_converter` wrote, record for
/// record: the same header and byte-identical record lines (renormalized quaternions included).
/// Only the record order differs: model_converter writes its hash-map order after reloading.
#[test]
fn bin_to_txt_matches_colmap_model_converter() {
    let model = read_model(bin_dir()).unwrap();
    let out = tempfile::tempdir().unwrap();
    write_model(out.path(), &model, ModelFormat::Text).unwrap();
    for name in FILES {
        let file = format!("{name}.txt");
        let ours = std::fs::read_to_string(out.path().join(&file)).unwrap();
        let colmap = std::fs::read_to_string(txt_dir().join(&file)).unwrap();
        let header = |s: &str| {
            s.lines()
                .take_while(|l| l.starts_with('#'))
                .map(String::from)
                .collect::<Vec<_>>()
        };
        assert_eq!(header(&ours), header(&colmap), "{file}");
        // Records: one line each, two for images (pose line + keypoint line).
        let per = if name == "images" { 2 } else { 1 };
        let records = |s: &str| {
            let lines: Vec<&str> = s.lines().filter(|l| !l.starts_with('#')).collect();
            let mut records: Vec<String> = lines.chunks(per).map(|c| c.join("\n")).collect();
            records.sort();
            records
        };
        let (a, b) = (records(&ours), records(&colmap));
        assert_eq!(a.len(), b.len(), "{file}");
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x, y, "{file}");
        }
    }
}

/// Parses `Label: value` from model_analyzer's log output.
fn analyzer_value(output: &str, label: &str) -> f64 {
    let line = output
        .lines()
        .find(|l| l.contains(&format!("{label}:")))
        .unwrap_or_else(|| panic!("no {label:?} in model_analyzer output:\n{output}"));
    let value = line
        .rsplit(':')
        .next()
        .unwrap()
        .trim()
        .trim_end_matches("px");
    value.parse().unwrap()
}

#[test]
fn colmap_model_analyzer_reads_what_we_write() {
    if !colmap_available() {
        eprintln!("SKIPPED: `colmap` is not on PATH; this test needs COLMAP 3.8");
        return;
    }
    let model = read_model(bin_dir()).unwrap();
    let stats = model.stats();
    for format in [ModelFormat::Binary, ModelFormat::Text] {
        let out = tempfile::tempdir().unwrap();
        write_model(out.path(), &model, format).unwrap();
        let run = Command::new("colmap")
            .args(["model_analyzer", "--path"])
            .arg(out.path())
            .env("QT_QPA_PLATFORM", "offscreen")
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&run.stdout),
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(run.status.success(), "model_analyzer failed:\n{text}");
        assert_eq!(analyzer_value(&text, "Registered images"), 12.0);
        assert_eq!(analyzer_value(&text, "Points"), stats.points as f64);
        assert_eq!(
            analyzer_value(&text, "Observations"),
            stats.observations as f64
        );
        // model_analyzer prints 6 decimals.
        let close = |label: &str, ours: f64| {
            let theirs = analyzer_value(&text, label);
            assert!((theirs - ours).abs() < 1e-6, "{label}: {theirs} vs {ours}");
        };
        close("Mean track length", stats.mean_track_length);
        close(
            "Mean observations per image",
            stats.mean_observations_per_image,
        );
        close("Mean reprojection error", stats.mean_stored_error_px);
    }
}

/// Measured on lund-mini: recomputed 0.6902944716140722 px vs stored 0.6902944716142271 px
/// (difference 1.5e-13 px): COLMAP's stored errors are the track means after its last BA.
#[test]
fn recomputed_reprojection_error_agrees_with_colmap() {
    let stats = read_model(bin_dir()).unwrap().stats();
    assert_eq!(stats.observations_behind_camera, 0);
    assert!((stats.mean_stored_error_px - 0.690294).abs() < 1e-6);
    let diff = (stats.mean_reprojection_error_px - stats.mean_stored_error_px).abs();
    assert!(diff < 1e-6, "recomputed {stats:?}");
    assert!(stats.mean_observation_error_px > 0.0);
    assert_eq!(stats.registered_images, 12);
    assert!((stats.mean_track_length - 1319.0 / 382.0).abs() < 1e-15);
}

fn synthetic_model() -> SparseModel {
    let mut model = SparseModel::default();
    let cameras = [
        Camera::new(
            CameraId(3),
            CameraModel::OpenCv,
            640,
            480,
            vec![500.0, 510.0, 320.5, 240.25, -0.1, 0.01, 1e-4, -2e-5],
        )
        .unwrap(),
        Camera::new(
            CameraId(1),
            CameraModel::SimplePinhole,
            100,
            80,
            vec![90.0, 50.0, 40.0],
        )
        .unwrap(),
    ];
    for camera in cameras {
        model.cameras.insert(camera.id, camera);
    }
    let q = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
    for (id, camera_id, name) in [(5, 3, "a b.jpg"), (2, 1, "dir/x.png")] {
        let image = Image {
            id: ImageId(id),
            camera_id: CameraId(camera_id),
            name: name.into(),
            cam_from_world: Isometry3::from_parts(Translation3::new(0.1, 1e-7, -3.0), q),
            points2d: vec![
                Point2D {
                    xy: Vector2::new(10.5, 20.25),
                    point3d_id: Some(Point3DId(7)),
                },
                Point2D {
                    xy: Vector2::new(1.0 / 3.0, 2.0),
                    point3d_id: None,
                },
            ],
        };
        model.images.insert(image.id, image);
    }
    model.points.insert(
        Point3DId(7),
        Point3D {
            xyz: Vector3::new(0.5, -1e-20, 4.0),
            rgb: [255, 0, 7],
            error: 0.25,
            track: vec![(ImageId(5), 0), (ImageId(2), 0)],
        },
    );
    // An image with no keypoints writes an empty second line in text.
    model.images.insert(
        ImageId(9),
        Image {
            id: ImageId(9),
            camera_id: CameraId(1),
            name: "empty.jpg".into(),
            cam_from_world: pose_from_qvec_tvec([1.0, 0.0, 0.0, 0.0], [0.0; 3]),
            points2d: vec![],
        },
    );
    model
}

#[test]
fn synthetic_model_round_trips_in_both_formats() {
    let model = synthetic_model();
    for format in [ModelFormat::Binary, ModelFormat::Text] {
        let out = tempfile::tempdir().unwrap();
        write_model(out.path(), &model, format).unwrap();
        let back = read_model(out.path()).unwrap();
        assert_eq!(back.cameras, model.cameras);
        assert_eq!(back.points, model.points);
        assert_eq!(
            back.images.keys().collect::<Vec<_>>(),
            model.images.keys().collect::<Vec<_>>()
        );
        for (id, image) in &model.images {
            let b = &back.images[id];
            assert_eq!(
                (&b.name, b.camera_id, &b.points2d),
                (&image.name, image.camera_id, &image.points2d)
            );
            let d = b
                .cam_from_world
                .rotation
                .angle_to(&image.cam_from_world.rotation);
            assert!(d < 1e-15);
        }
        // No record order in memory: ids ascending.
        assert_eq!(back.order.images, vec![ImageId(2), ImageId(5), ImageId(9)]);
        // Writing what we read gives the same bytes.
        let again = tempfile::tempdir().unwrap();
        write_model(again.path(), &back, format).unwrap();
        for name in FILES {
            let file = format!("{name}.{}", format.extension());
            assert_eq!(
                std::fs::read(out.path().join(&file)).unwrap(),
                std::fs::read(again.path().join(&file)).unwrap()
            );
        }
    }
}

#[test]
fn inconsistent_model_is_an_error_naming_the_file() {
    let mut model = synthetic_model();
    model
        .points
        .get_mut(&Point3DId(7))
        .unwrap()
        .track
        .push((ImageId(5), 1));
    let out = tempfile::tempdir().unwrap();
    write_model(out.path(), &model, ModelFormat::Binary).unwrap();
    let err = read_model(out.path()).unwrap_err().to_string();
    assert!(
        err.contains("points3D.bin") && err.contains("track element (5, 1)"),
        "{err}"
    );
}
