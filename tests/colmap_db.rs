//! The COLMAP database reader and writer against the real fixture (fixtures/lund-mini).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::camera::{Camera, CameraModel};
use glomesh::ids::{CameraId, ImageId};
use glomesh::io::colmap_db::{
    image_ids_from_pair_id, pair_id, ColmapDatabase, DatabaseWriter, DbCamera, DbImage,
    Descriptors, Keypoints, TwoViewConfig, TwoViewGeometry,
};
use glomesh::io::colmap_model::read_model;
use nalgebra::{Matrix3, Vector3};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn fixture_db() -> PathBuf {
    fixture().join("database.db")
}

/// One integer from an SQL query, through the `sqlite3` program when it is installed (an
/// implementation independent of ours), else through rusqlite directly.
fn sql_count(db: &Path, sql: &str) -> u64 {
    if let Ok(out) = Command::new("sqlite3")
        .arg("-readonly")
        .arg(db)
        .arg(sql)
        .output()
    {
        if out.status.success() {
            let text = String::from_utf8_lossy(&out.stdout);
            return text.trim().parse().unwrap_or(0);
        }
    }
    let conn =
        rusqlite::Connection::open_with_flags(db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap();
    let n: Option<i64> = conn.query_row(sql, [], |r| r.get(0)).unwrap();
    n.unwrap_or(0) as u64
}

#[test]
fn counts_match_sqlite_queries() {
    let path = fixture_db();
    let db = ColmapDatabase::open(&path).unwrap();
    let counts = db.counts().unwrap();
    assert_eq!(
        counts.cameras,
        sql_count(&path, "SELECT COUNT(*) FROM cameras")
    );
    assert_eq!(counts.images, 12);
    assert_eq!(
        counts.keypoints,
        sql_count(&path, "SELECT SUM(rows) FROM keypoints")
    );
    assert_eq!(
        counts.matches,
        sql_count(&path, "SELECT SUM(rows) FROM matches")
    );
    assert_eq!(
        counts.matched_pairs,
        sql_count(&path, "SELECT COUNT(*) FROM matches WHERE rows > 0")
    );
    for config in TwoViewConfig::ALL {
        let sql = format!(
            "SELECT COUNT(*) FROM two_view_geometries WHERE config = {}",
            config as i64
        );
        assert_eq!(
            counts.two_view_geometries[config.name()],
            sql_count(&path, &sql),
            "{config:?}"
        );
    }
    assert_eq!(counts.two_view_geometries["CALIBRATED"], 33);

    // Decoded tables agree with the counts, row for row.
    let keypoints = db.all_keypoints().unwrap();
    assert_eq!(keypoints.len(), 12);
    for (id, k) in &keypoints {
        let sql = format!("SELECT rows FROM keypoints WHERE image_id = {}", id.0);
        assert_eq!(k.len() as u64, sql_count(&path, &sql));
        assert_eq!(k.cols, 6);
        for i in 0..k.len() {
            let [x, y] = k.xy(i);
            assert!((0.0..=512.0).contains(&x) && (0.0..=384.0).contains(&y));
        }
        let d = db.descriptors(*id).unwrap().unwrap();
        assert_eq!(d.len(), k.len());
    }
    let matches = db.matches().unwrap();
    assert_eq!(
        matches.iter().map(|m| m.matches.len() as u64).sum::<u64>(),
        counts.matches
    );
    for m in &matches {
        assert!(m.image_id1 < m.image_id2);
        let (n1, n2) = (
            keypoints[&m.image_id1].len() as u32,
            keypoints[&m.image_id2].len() as u32,
        );
        assert!(m.matches.iter().all(|[a, b]| *a < n1 && *b < n2));
    }
    let geometries = db.two_view_geometries().unwrap();
    assert_eq!(
        geometries.len() as u64,
        sql_count(&path, "SELECT COUNT(*) FROM two_view_geometries")
    );
    assert_eq!(
        geometries
            .iter()
            .map(|g| g.inlier_matches.len() as u64)
            .sum::<u64>(),
        counts.inlier_matches
    );
    for g in geometries
        .iter()
        .filter(|g| g.config == TwoViewConfig::Calibrated)
    {
        // An essential matrix has rank 2 and two equal singular values; qvec is a unit quaternion.
        let e = g.e.unwrap();
        let sv = e.svd(false, false).singular_values;
        let mut s: Vec<f64> = sv.iter().copied().collect();
        s.sort_by(|a, b| b.total_cmp(a));
        assert!(
            s[2] < 1e-6 * s[0] && (s[0] - s[1]).abs() < 1e-6 * s[0],
            "E singular values {s:?}"
        );
        // COLMAP 3.8's matcher stores qvec/tvec without estimating them (zeros, negative zero
        // included) unless TwoViewGeometry.compute_relative_pose is set.
        assert!(g.qvec.unwrap().iter().all(|v| *v == 0.0));
        assert!(g.tvec.unwrap().iter().all(|v| *v == 0.0));
        // F is rank 2.
        let f = g.f.unwrap();
        assert!(f.determinant().abs() < 1e-9 * f.norm().powi(3));
    }
}

#[test]
fn database_matches_the_model_colmap_built_from_it() {
    let db = ColmapDatabase::open(fixture_db()).unwrap();
    let images = db.images().unwrap();
    let cameras = db.cameras().unwrap();
    let model = read_model(fixture().join("sparse/0")).unwrap();
    assert!(cameras[&CameraId(1)].prior_focal_length);
    assert_eq!(cameras[&CameraId(1)].camera.params[0], 512.0);
    for (id, image) in &model.images {
        assert_eq!(images[id].name, image.name);
        // The mapper copies keypoint positions (f32) into points2D (f64).
        let keypoints = db.keypoints(*id).unwrap().unwrap();
        assert_eq!(keypoints.len(), image.points2d.len());
        for (i, p) in image.points2d.iter().enumerate() {
            let [x, y] = keypoints.xy(i);
            assert_eq!((p.xy.x, p.xy.y), (f64::from(x), f64::from(y)));
        }
    }
    assert!(
        images[&ImageId(1)].prior_t[0].is_some(),
        "GPS prior from EXIF"
    );
    assert!(images[&ImageId(1)].prior_q.iter().all(Option::is_none));
}

fn copy_database(from: &ColmapDatabase, to: &Path) {
    let mut w = DatabaseWriter::create(to).unwrap();
    for camera in from.cameras().unwrap().values() {
        w.add_camera(camera).unwrap();
    }
    for image in from.images().unwrap().values() {
        w.add_image(image).unwrap();
        w.add_keypoints(image.id, &from.keypoints(image.id).unwrap().unwrap())
            .unwrap();
        w.add_descriptors(image.id, &from.descriptors(image.id).unwrap().unwrap())
            .unwrap();
    }
    for m in from.matches().unwrap() {
        w.add_matches(m.image_id1, m.image_id2, &m.matches).unwrap();
    }
    for g in from.two_view_geometries().unwrap() {
        w.add_two_view_geometry(&g).unwrap();
    }
    w.finish().unwrap();
}

fn schema(path: &Path) -> Vec<(String, String, String, Option<String>)> {
    let conn =
        rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap();
    let mut stmt = conn
        .prepare("SELECT type, name, tbl_name, sql FROM sqlite_master ORDER BY name")
        .unwrap();
    let rows = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap();
    rows.map(Result::unwrap).collect()
}

#[test]
fn written_database_reads_back_equal_with_colmaps_schema() {
    let from = ColmapDatabase::open(fixture_db()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let to_path = dir.path().join("copy.db");
    copy_database(&from, &to_path);
    let to = ColmapDatabase::open(&to_path).unwrap();
    assert_eq!(to.cameras().unwrap(), from.cameras().unwrap());
    assert_eq!(to.images().unwrap(), from.images().unwrap());
    assert_eq!(to.all_keypoints().unwrap(), from.all_keypoints().unwrap());
    assert_eq!(to.matches().unwrap(), from.matches().unwrap());
    assert_eq!(
        to.two_view_geometries().unwrap(),
        from.two_view_geometries().unwrap()
    );
    assert_eq!(to.counts().unwrap(), from.counts().unwrap());
    for id in from.images().unwrap().keys() {
        assert_eq!(to.descriptors(*id).unwrap(), from.descriptors(*id).unwrap());
    }
    assert_eq!(schema(&to_path), schema(&fixture_db()));
    let version = |p: &Path| -> i64 {
        rusqlite::Connection::open(p)
            .unwrap()
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .unwrap()
    };
    assert_eq!(version(&to_path), version(&fixture_db()));
    // Writing over an existing file is refused.
    assert!(DatabaseWriter::create(&to_path)
        .unwrap_err()
        .to_string()
        .contains("exists"));
}

/// COLMAP itself reads our database: point_triangulator takes its cameras, images, keypoints
/// and two-view geometries and triangulates the fixture's poses.
#[test]
fn colmap_point_triangulator_accepts_our_database() {
    if Command::new("colmap").arg("help").output().is_err() {
        eprintln!("SKIPPED: `colmap` is not on PATH; this test needs COLMAP 3.8");
        return;
    }
    let from = ColmapDatabase::open(fixture_db()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let db_path = dir.path().join("ours.db");
    copy_database(&from, &db_path);
    let out = dir.path().join("tri");
    std::fs::create_dir(&out).unwrap();
    let run = Command::new("colmap")
        .arg("point_triangulator")
        .arg("--database_path")
        .arg(&db_path)
        .arg("--image_path")
        .arg(fixture().join("images"))
        .arg("--input_path")
        .arg(fixture().join("sparse/0"))
        .arg("--output_path")
        .arg(&out)
        .env("QT_QPA_PLATFORM", "offscreen")
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let model = read_model(&out).unwrap();
    assert_eq!(model.images.len(), 12);
    assert!(model.points.len() > 200, "{} points", model.points.len());
}

#[test]
fn synthetic_database_round_trips_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.db");
    let cameras = [
        DbCamera {
            camera: Camera::new(
                CameraId(1),
                CameraModel::OpenCv,
                640,
                480,
                vec![500.0, 501.0, 320.0, 240.0, 0.1, -0.01, 1e-3, 2e-3],
            )
            .unwrap(),
            prior_focal_length: true,
        },
        DbCamera {
            camera: Camera::new(
                CameraId(4),
                CameraModel::Radial,
                100,
                50,
                vec![80.0, 50.0, 25.0, 0.2, 0.0],
            )
            .unwrap(),
            prior_focal_length: false,
        },
    ];
    let mut image = DbImage::new(ImageId(3), "c.jpg", CameraId(4));
    image.prior_q = [Some(1.0), Some(0.0), Some(0.0), Some(0.0)];
    image.prior_t = [Some(1.5), None, Some(-2.0)];
    let images = [
        DbImage::new(ImageId(1), "a.jpg", CameraId(1)),
        DbImage::new(ImageId(2), "sub/b.jpg", CameraId(1)),
        image,
    ];
    let keypoints = [
        Keypoints::from_xy(&[[1.5, 2.5], [3.0, 4.0], [10.0, 11.0]]),
        Keypoints {
            cols: 4,
            data: vec![1.0, 2.0, 3.0, 0.5, 5.0, 6.0, 7.0, -0.5],
        },
        Keypoints {
            cols: 6,
            data: vec![1.0, 2.0, 1.0, 0.0, 0.0, 1.0],
        },
    ];
    let mut w = DatabaseWriter::create(&path).unwrap();
    for c in &cameras {
        w.add_camera(c).unwrap();
    }
    for (image, k) in images.iter().zip(&keypoints) {
        w.add_image(image).unwrap();
        w.add_keypoints(image.id, k).unwrap();
        w.add_descriptors(
            image.id,
            &Descriptors::sift((0..k.len() * 128).map(|i| (i % 251) as u8).collect()),
        )
        .unwrap();
    }
    // Given as (2, 1): stored as pair (1, 2) with the columns swapped.
    w.add_matches(ImageId(2), ImageId(1), &[[0, 2], [1, 0]])
        .unwrap();
    w.add_matches(ImageId(1), ImageId(3), &[]).unwrap();
    let geometry = TwoViewGeometry {
        image_id1: ImageId(1),
        image_id2: ImageId(2),
        config: TwoViewConfig::Calibrated,
        inlier_matches: vec![[2, 0]],
        f: Some(Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.5)),
        e: Some(Matrix3::identity()),
        h: None,
        qvec: Some([0.5, 0.5, 0.5, 0.5]),
        tvec: Some(Vector3::new(1.0, 0.0, -1.0)),
    };
    w.add_two_view_geometry(&geometry).unwrap();
    let degenerate = TwoViewGeometry {
        image_id1: ImageId(2),
        image_id2: ImageId(3),
        config: TwoViewConfig::Multiple,
        inlier_matches: vec![],
        f: None,
        e: None,
        h: None,
        qvec: None,
        tvec: None,
    };
    w.add_two_view_geometry(&degenerate).unwrap();
    w.finish().unwrap();

    let db = ColmapDatabase::open(&path).unwrap();
    let expected: BTreeMap<_, _> = cameras.iter().map(|c| (c.camera.id, c.clone())).collect();
    assert_eq!(db.cameras().unwrap(), expected);
    let expected: BTreeMap<_, _> = images.iter().map(|i| (i.id, i.clone())).collect();
    assert_eq!(db.images().unwrap(), expected);
    for (image, k) in images.iter().zip(&keypoints) {
        assert_eq!(&db.keypoints(image.id).unwrap().unwrap(), k);
    }
    assert_eq!(db.keypoints(ImageId(99)).unwrap(), None);
    let matches = db.matches().unwrap();
    assert_eq!(
        (matches[0].image_id1, matches[0].image_id2),
        (ImageId(1), ImageId(2))
    );
    assert_eq!(matches[0].matches, vec![[2, 0], [0, 1]]);
    assert!(matches[1].matches.is_empty());
    assert_eq!(
        db.two_view_geometries().unwrap(),
        vec![geometry.clone(), degenerate]
    );
    // F is stored row-major: the blob's third value is F[0][2].
    let conn = rusqlite::Connection::open(&path).unwrap();
    let blob: Vec<u8> = conn
        .query_row(
            "SELECT F FROM two_view_geometries WHERE pair_id = ?1",
            [pair_id(ImageId(1), ImageId(2)) as i64],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(f64::from_le_bytes(blob[16..24].try_into().unwrap()), 3.0);
    assert_eq!(
        image_ids_from_pair_id(pair_id(ImageId(3), ImageId(1))),
        (ImageId(1), ImageId(3))
    );
    let counts = db.counts().unwrap();
    assert_eq!(
        (counts.matched_pairs, counts.matches, counts.inlier_matches),
        (1, 2, 1)
    );
    assert_eq!(counts.two_view_geometries["MULTIPLE"], 1);
}

#[test]
fn match_indices_are_checked_against_keypoint_counts() {
    let db = ColmapDatabase::open(fixture_db()).unwrap();
    db.check_match_indices().unwrap();
    let counts = db.keypoint_counts().unwrap();
    assert_eq!(counts.values().sum::<usize>(), 18729);

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-index.db");
    let mut w = DatabaseWriter::create(&path).unwrap();
    let camera = Camera::new(
        CameraId(1),
        CameraModel::SimplePinhole,
        10,
        10,
        vec![10.0, 5.0, 5.0],
    )
    .unwrap();
    w.add_camera(&DbCamera {
        camera,
        prior_focal_length: false,
    })
    .unwrap();
    for id in [1, 2] {
        w.add_image(&DbImage::new(ImageId(id), format!("{id}.jpg"), CameraId(1)))
            .unwrap();
        w.add_keypoints(ImageId(id), &Keypoints::from_xy(&[[1.0, 1.0], [2.0, 2.0]]))
            .unwrap();
    }
    w.add_matches(ImageId(1), ImageId(2), &[[0, 1], [1, 2]])
        .unwrap();
    w.finish().unwrap();
    let err = ColmapDatabase::open(&path)
        .unwrap()
        .check_match_indices()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad-index.db") && err.contains("match (1, 2) is out of range"),
        "{err}"
    );
}

#[test]
fn malformed_blobs_are_errors_naming_table_and_row() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("blobs.db");
    std::fs::copy(fixture_db(), &path).unwrap();
    let conn = rusqlite::Connection::open(&path).unwrap();
    conn.execute_batch(
        "UPDATE keypoints SET cols = 3 WHERE image_id = 2;
         UPDATE keypoints SET rows = 0, cols = -1, data = NULL WHERE image_id = 3;
         UPDATE descriptors SET data = x'00' WHERE image_id = 4;
         UPDATE matches SET rows = rows + 1 WHERE rows > 0;
         UPDATE two_view_geometries SET config = 12;",
    )
    .unwrap();
    drop(conn);
    let db = ColmapDatabase::open(&path).unwrap();
    let err = db.keypoints(ImageId(2)).unwrap_err().to_string();
    assert!(
        err.contains("blobs.db: table keypoints, image_id 2: cols is 3"),
        "{err}"
    );
    assert!(db.keypoints(ImageId(3)).unwrap().unwrap().is_empty());
    let err = db.descriptors(ImageId(4)).unwrap_err().to_string();
    assert!(
        err.contains("table descriptors, image_id 4: data has 1 bytes"),
        "{err}"
    );
    let err = db.matches().unwrap_err().to_string();
    assert!(
        err.contains("table matches, pair_id") && err.contains("x2 u32"),
        "{err}"
    );
    let err = db.two_view_geometries().unwrap_err().to_string();
    assert!(err.contains("unknown config 12"), "{err}");
    let err = db.counts().unwrap_err().to_string();
    assert!(
        err.contains("unknown config 12 (known: 0..=8) in 66 rows"),
        "{err}"
    );
}
