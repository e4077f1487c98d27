//! Unit tests of the database reader (pair ids, configs, camera and column checks).

use super::*;

#[test]
fn pair_ids_round_trip_and_order() {
    let (a, b) = (ImageId(7), ImageId(3));
    assert_eq!(pair_id(a, b), pair_id(b, a));
    assert_eq!(pair_id(b, a), 2_147_483_647 * 3 + 7);
    assert_eq!(image_ids_from_pair_id(pair_id(a, b)), (b, a));
    let big = (ImageId(2_147_483_646), ImageId(2_147_483_645));
    assert_eq!(
        image_ids_from_pair_id(pair_id(big.0, big.1)),
        (big.1, big.0)
    );
}

/// A one-camera database at `dir/name` whose camera row is then changed by `sql`.
fn database_with(dir: &Path, name: &str, sql: &str) -> ColmapDatabase {
    let path = dir.join(name);
    let mut w = DatabaseWriter::create(&path).unwrap();
    let camera = Camera::new(
        CameraId(7),
        CameraModel::Pinhole,
        64,
        48,
        vec![50.0, 51.0, 32.0, 24.0],
    )
    .unwrap();
    w.add_camera(&DbCamera {
        camera,
        prior_focal_length: false,
    })
    .unwrap();
    w.add_image(&DbImage::new(ImageId(2), "a.jpg", CameraId(7)))
        .unwrap();
    w.finish().unwrap();
    let conn = Connection::open(&path).unwrap();
    conn.execute_batch(sql).unwrap();
    drop(conn);
    ColmapDatabase::open(&path).unwrap()
}

fn focal_blob(fx: f64) -> String {
    let bytes: Vec<u8> = [fx, 51.0, 32.0, 24.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn unusable_cameras_are_errors_naming_the_camera() {
    let dir = tempfile::tempdir().unwrap();
    let ok = database_with(dir.path(), "ok.db", "");
    assert_eq!(ok.cameras().unwrap().len(), 1);
    let cases = [
        (
            "UPDATE cameras SET width = 0, height = 0".to_string(),
            "size 0x0",
        ),
        (
            format!("UPDATE cameras SET params = x'{}'", focal_blob(0.0)),
            "focal length fx is 0",
        ),
        (
            format!("UPDATE cameras SET params = x'{}'", focal_blob(f64::NAN)),
            "parameter fx is NaN",
        ),
    ];
    for (k, (sql, what)) in cases.iter().enumerate() {
        let db = database_with(dir.path(), &format!("bad{k}.db"), sql);
        let err = db.cameras().unwrap_err().to_string();
        assert!(
            err.contains("table cameras, camera_id 7: ") && err.contains(what),
            "{err}"
        );
    }
}

#[test]
fn column_type_errors_name_the_table_and_row() {
    let dir = tempfile::tempdir().unwrap();
    let db = database_with(dir.path(), "text.db", "UPDATE cameras SET width = 'wide'");
    let err = db.cameras().unwrap_err().to_string();
    assert!(
        err.contains("text.db: table cameras, camera_id 7: sqlite: Invalid column type Text"),
        "{err}"
    );
    let db = database_with(
        dir.path(),
        "image.db",
        "UPDATE images SET camera_id = 'one'",
    );
    let err = db.images().unwrap_err().to_string();
    assert!(
        err.contains("table images, image_id 2: sqlite: Invalid column type Text"),
        "{err}"
    );
}

#[test]
fn config_ids() {
    for (i, c) in TwoViewConfig::ALL.iter().enumerate() {
        assert_eq!(TwoViewConfig::from_id(i as i64), Some(*c));
    }
    assert_eq!(TwoViewConfig::from_id(9), None);
    assert_eq!(
        TwoViewConfig::PlanarOrPanoramic.name(),
        "PLANAR_OR_PANORAMIC"
    );
}

#[test]
fn a_writer_dropped_before_finish_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("never.db");
    let mut w = DatabaseWriter::create(&path).unwrap();
    w.add_image(&DbImage::new(ImageId(1), "a.jpg", crate::ids::CameraId(1)))
        .unwrap();
    drop(w);
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
    // And a finished one is there, without its temp file.
    let w = DatabaseWriter::create(&path).unwrap();
    w.finish().unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["never.db".to_string()]);
}
