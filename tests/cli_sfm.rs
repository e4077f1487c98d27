//! `glomesh sfm` on the bundled scene, and a missing database giving one clear error line.

use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::io::colmap_model::read_model;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

#[test]
fn sfm_writes_binary_text_and_stats() {
    let out = tempfile::tempdir().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("sfm")
        .arg("--database")
        .arg(fixture().join("database.db"))
        .arg("--images")
        .arg(fixture().join("images"))
        .arg("--output")
        .arg(out.path())
        .arg("--text")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let model = read_model(out.path().join("0")).unwrap();
    let text = read_model(out.path().join("0-txt")).unwrap();
    assert_eq!(model.points.len(), text.points.len());
    assert!(model.points.values().any(|p| p.rgb != [128, 128, 128]));
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("sfm.json")).unwrap()).unwrap();
    assert_eq!(stats["registered_images"], model.images.len());
    assert!(
        stdout.contains(&format!(
            "images       {} registered of 12",
            model.images.len()
        )),
        "{stdout}"
    );
    // No temp directories left behind.
    let leftovers: Vec<_> = std::fs::read_dir(out.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn sfm_on_a_missing_database_is_one_error_line() {
    let out = tempfile::tempdir().unwrap();
    let missing = out.path().join("nope.db");
    let output = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("sfm")
        .arg("--database")
        .arg(&missing)
        .arg("--output")
        .arg(out.path().join("sparse"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("error: ")
            && stderr.contains("nope.db")
            && stderr.contains("no such file"),
        "{stderr}"
    );
    assert!(!out.path().join("sparse").exists());
}
