//! `glomesh reconstruct`: photos to a mesh through COLMAP's features, our mapper, training and
//! the mesh stage; a rerun skips what is done; bad folders are one line before any work.

use std::path::Path;
use std::process::Command;

fn glomesh(args: &[&str], path_env: Option<&str>) -> std::process::Output {
    let runtime = tempfile::tempdir().unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_glomesh"));
    command.args(args).env("XDG_RUNTIME_DIR", runtime.path());
    if let Some(path) = path_env {
        command.env("PATH", path);
    }
    command.output().expect("glomesh runs")
}

fn fixture_images() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/images")
}

fn one_line_error(out: &std::process::Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

#[test]
fn bad_folders_are_one_line_and_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    let p = photos.to_str().unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["0 photos"],
    );
    let images: Vec<_> = std::fs::read_dir(fixture_images())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    std::fs::copy(&images[0], photos.join("a.jpg")).unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["1 photos"],
    );
    std::fs::write(photos.join("b.jpg"), b"not a jpeg").unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["b.jpg", "not a readable image"],
    );
    let small = image::DynamicImage::new_rgb8(64, 48);
    small.save(photos.join("b.jpg")).unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["b.jpg", "64×48", "one size"],
    );
    assert!(!run.exists(), "a failed check created the run directory");
    // No COLMAP on the PATH: named, with the install command.
    std::fs::copy(&images[1], photos.join("b.jpg")).unwrap();
    let out = glomesh(&["reconstruct", p, "--output", run_s], Some("/nonexistent"));
    one_line_error(&out, &["colmap", "apt-get install colmap"]);
}

#[test]
fn photos_to_a_mesh_and_a_rerun_skips_every_stage() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let images = fixture_images();
    let args = [
        "reconstruct",
        images.to_str().unwrap(),
        "--output",
        run.to_str().unwrap(),
        "--quality",
        "preview",
        "--steps",
        "40",
    ];
    let out = glomesh(&args, None);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in [
        "mesh.obj",
        "mesh.glb",
        "config.toml",
        "01-features/database.db",
        "02-sfm/0/images.bin",
    ] {
        assert!(run.join(file).is_file(), "{file} missing\n{stdout}");
    }
    let mesh = glomesh::mesh::read_mesh(run.join("mesh.obj")).unwrap();
    assert!(mesh.faces.len() > 100, "{} faces", mesh.faces.len());
    assert!(stdout.contains("of 12 photos registered"), "{stdout}");
    let again = glomesh(&args, None);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(stdout.matches("done before").count(), 4, "{stdout}");
    assert_eq!(
        glomesh::mesh::read_mesh(run.join("mesh.obj")).unwrap(),
        mesh
    );
}
