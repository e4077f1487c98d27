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

fn sfm(output: &Path, text: bool) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_glomesh"));
    command
        .arg("sfm")
        .arg("--database")
        .arg(fixture().join("database.db"))
        .arg("--output")
        .arg(output);
    if text {
        command.arg("--text");
    }
    command.output().unwrap()
}

/// Every file under `dir` with its bytes, sorted by path.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else {
                files.push((path.clone(), std::fs::read(&path).unwrap()));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn a_rerun_replaces_all_outputs_or_none() {
    let out = tempfile::tempdir().unwrap();
    assert!(sfm(out.path(), true).status.success());

    // A user's file inside the model directory: refused, nothing touched, no temp left.
    std::fs::write(out.path().join("0/notes.txt"), b"mine").unwrap();
    let before = snapshot(out.path());
    let refused = sfm(out.path(), true);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("notes.txt") && stderr.contains("not part of a COLMAP model"));
    assert_eq!(snapshot(out.path()), before);
    std::fs::remove_file(out.path().join("0/notes.txt")).unwrap();

    // sfm.json taken by a directory: refused before any model is moved into place.
    std::fs::remove_file(out.path().join("sfm.json")).unwrap();
    std::fs::create_dir(out.path().join("sfm.json")).unwrap();
    let before = snapshot(out.path());
    let refused = sfm(out.path(), true);
    assert!(!refused.status.success());
    assert_eq!(snapshot(out.path()), before);
    std::fs::remove_dir(out.path().join("sfm.json")).unwrap();

    // A run without --text removes the text model of the earlier one (it would describe
    // another model) and leaves no temp behind.
    assert!(sfm(out.path(), false).status.success());
    assert!(!out.path().join("0-txt").exists());
    let names: Vec<String> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut names = names;
    names.sort();
    assert_eq!(names, ["0", "sfm.json"]);
}

#[test]
fn a_second_run_into_a_locked_output_is_refused() {
    // This test process stands in for a running glomesh: its pid is alive.
    let out = tempfile::tempdir().unwrap();
    let lock = out.path().join(".glomesh.lock");
    std::fs::write(&lock, std::process::id().to_string()).unwrap();
    let expected = format!("another glomesh run (pid {})", std::process::id());

    let refused = sfm(out.path(), false);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&expected), "{stderr}");
    assert!(!out.path().join("0").exists());

    let train = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("train")
        .arg("--model")
        .arg(fixture().join("sparse/0"))
        .arg("--images")
        .arg(fixture().join("images"))
        .arg("--output")
        .arg(out.path())
        .args(["--steps", "1", "--downscale", "8"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&train.stderr);
    assert_eq!(train.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&expected), "{stderr}");
    // The holder's lock is left alone; a lock whose holder is gone is taken over.
    assert!(lock.exists());
    std::fs::write(&lock, "0").unwrap();
    assert!(sfm(out.path(), false).status.success());
    assert!(!lock.exists());
}
