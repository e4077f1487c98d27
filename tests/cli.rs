//! The `glomesh` binary: `colmap-info` on the fixture, and bad input giving one clear error line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn glomesh(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .output()
        .expect("run glomesh")
}

fn info(path: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec!["colmap-info".as_ref(), path.as_os_str()];
    args.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
    glomesh(&args)
}

/// Exactly one line on stderr, `error: ...` naming `file`, a non-zero exit and no panic.
fn assert_one_error_line(out: &Output, file: &str, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "exit status 0; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    assert!(lines[0].contains(file), "does not name {file}: {stderr}");
    assert!(lines[0].contains(what), "does not say {what:?}: {stderr}");
    stderr
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn truncate_to_half(path: &Path) {
    let len = std::fs::metadata(path).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
}

#[test]
fn help_lists_colmap_info() {
    let out = glomesh(&["--help".as_ref()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("colmap-info"));
}

#[test]
fn database_summary() {
    let db = fixture().join("database.db");
    let images = fixture().join("images");
    let out = info(&db, &["--images", images.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for expected in [
        "cameras: 1",
        "images: 12",
        "keypoints: 18729 total, 1560.8 per image",
        "matched pairs: 54 (3602 matches)",
        "two-view geometries: 66",
        "CALIBRATED: 33",
        "UNCALIBRATED: 8",
        "image files checked: 12",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in:\n{text}");
    }
    let out = info(&db, &["--json"]);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["kind"], "database");
    assert_eq!(json["keypoints"], 18729);
    assert_eq!(json["two_view_geometries"]["UNDEFINED"], 24);
    assert_eq!(json["two_view_geometries"]["WATERMARK"], 0);
}

#[test]
fn model_summary_bin_and_txt() {
    for (dir, format) in [("sparse/0", "Binary"), ("sparse_txt", "Text")] {
        let out = info(&fixture().join(dir), &["--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(json["kind"], "model");
        assert_eq!(json["format"], format);
        assert_eq!(json["registered_images"], 12);
        assert_eq!(json["points"], 382);
        assert_eq!(json["observations"], 1319);
        let error = json["mean_reprojection_error_px"].as_f64().unwrap();
        assert!((error - 0.690294).abs() < 1e-6, "{error}");
    }
    let images = fixture().join("images");
    let out = info(
        &fixture().join("sparse/0"),
        &["--images", images.to_str().unwrap()],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("mean track length: 3.452880"), "{text}");
    assert!(text.contains("image files checked: 12"), "{text}");
}

#[test]
fn missing_path() {
    let out = info(Path::new("/nonexistent/glomesh.db"), &[]);
    assert_one_error_line(&out, "/nonexistent/glomesh.db", "no such file");
}

#[test]
fn truncated_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("truncated.db");
    std::fs::copy(fixture().join("database.db"), &db).unwrap();
    truncate_to_half(&db);
    assert_one_error_line(&info(&db, &[]), "truncated.db", "truncated");
}

#[test]
fn foreign_sqlite_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("foreign.db");
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute_batch("CREATE TABLE birds (name TEXT); INSERT INTO birds VALUES ('tit');")
        .unwrap();
    drop(conn);
    assert_one_error_line(&info(&db, &[]), "foreign.db", "not a COLMAP database");
}

#[test]
fn non_sqlite_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("notes.db");
    std::fs::write(
        &file,
        "these are not the tables you are looking for\n".repeat(10),
    )
    .unwrap();
    assert_one_error_line(&info(&file, &[]), "notes.db", "not an SQLite database");
    let empty = dir.path().join("empty.db");
    std::fs::write(&empty, "").unwrap();
    assert_one_error_line(&info(&empty, &[]), "empty.db", "empty file");
}

#[test]
fn truncated_model_files() {
    for name in ["cameras.bin", "images.bin", "points3D.bin"] {
        let dir = tempfile::tempdir().unwrap();
        copy_dir(&fixture().join("sparse/0"), dir.path());
        truncate_to_half(&dir.path().join(name));
        assert_one_error_line(&info(dir.path(), &[]), name, "truncated");
    }
}

#[test]
fn corrupt_text_model() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&fixture().join("sparse_txt"), dir.path());
    let path = dir.path().join("points3D.txt");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replacen(" 191 162 126 ", " 191 962 126 ", 1)).unwrap();
    assert_one_error_line(&info(dir.path(), &[]), "points3D.txt", "line 4");
}

#[test]
fn directory_without_model() {
    let dir = tempfile::tempdir().unwrap();
    assert_one_error_line(
        &info(dir.path(), &[]),
        &dir.path().display().to_string(),
        "no cameras.bin",
    );
}

#[test]
fn missing_and_corrupt_image_files() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&fixture().join("images"), dir.path());
    std::fs::remove_file(dir.path().join("07.jpg")).unwrap();
    let images = dir.path().to_str().unwrap();
    let model = fixture().join("sparse/0");
    assert_one_error_line(
        &info(&model, &["--images", images]),
        "07.jpg",
        "no such file",
    );
    let db = fixture().join("database.db");
    assert_one_error_line(&info(&db, &["--images", images]), "07.jpg", "no such file");
    std::fs::write(dir.path().join("07.jpg"), b"\xff\xd8\xff garbage").unwrap();
    assert_one_error_line(
        &info(&model, &["--images", images]),
        "07.jpg",
        "truncated: the JPEG data ends before its end-of-image marker",
    );
    std::fs::write(dir.path().join("07.jpg"), b"\x89PNG garbage").unwrap();
    assert_one_error_line(
        &info(&model, &["--images", images]),
        "07.jpg",
        "cannot decode",
    );
}

#[test]
fn image_of_the_wrong_size() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&fixture().join("images"), dir.path());
    image::RgbImage::new(64, 48)
        .save(dir.path().join("03.jpg"))
        .unwrap();
    let out = info(
        &fixture().join("sparse/0"),
        &["--images", dir.path().to_str().unwrap()],
    );
    assert_one_error_line(&out, "03.jpg", "image is 64x48 but camera 1 is 512x384");
}

#[test]
fn unknown_camera_model_id_in_cameras_bin() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&fixture().join("sparse/0"), dir.path());
    // cameras.bin: u64 count, then u32 camera_id and the i32 model id at byte 12.
    let path = dir.path().join("cameras.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[12..16].copy_from_slice(&99i32.to_le_bytes());
    std::fs::write(&path, bytes).unwrap();
    assert_one_error_line(
        &info(dir.path(), &[]),
        "cameras.bin",
        "unknown camera model id 99",
    );
}

#[test]
fn unknown_camera_model_id_in_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("model99.db");
    std::fs::copy(fixture().join("database.db"), &db).unwrap();
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute("UPDATE cameras SET model = 99", []).unwrap();
    drop(conn);
    assert_one_error_line(&info(&db, &[]), "model99.db", "unknown camera model id 99");
}

#[test]
fn bad_keypoint_blob_in_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("badblob.db");
    std::fs::copy(fixture().join("database.db"), &db).unwrap();
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute("UPDATE cameras SET params = x'0102'", [])
        .unwrap();
    drop(conn);
    assert_one_error_line(&info(&db, &[]), "badblob.db", "params blob");
}
