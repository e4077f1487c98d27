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
        &["0 photo(s)"],
    );
    let images: Vec<_> = std::fs::read_dir(fixture_images())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    std::fs::copy(&images[0], photos.join("a.jpg")).unwrap();
    one_line_error(
        &glomesh(&["reconstruct", p, "--output", run_s], None),
        &["1 photo(s)"],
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
    // The output may not be the images folder or inside it.
    std::fs::copy(&images[1], photos.join("b.jpg")).unwrap();
    let inside = photos.join("run");
    let out = glomesh(
        &["reconstruct", p, "--output", inside.to_str().unwrap()],
        None,
    );
    one_line_error(&out, &["--output", "IMAGES_DIR"]);
    // Photos in a subfolder are not read (COLMAP gets the checked list).
    std::fs::create_dir(photos.join("sub")).unwrap();
    std::fs::write(photos.join("sub/c.jpg"), b"not a jpeg").unwrap();
    // No COLMAP on the PATH: named, with the install command.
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

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Killed (SIGKILL) after its first training checkpoint, the same command again resumes the
/// training from it and ends with the uninterrupted run's mesh, byte for byte: lavapipe on one
/// thread sums its float atomics in one order, and a resume restores every bit of the state.
/// The killed run reuses the uninterrupted run's features and SfM stages (their manifests
/// match), so COLMAP's own thread timing does not enter.
#[test]
fn killed_during_training_the_same_command_resumes_to_the_same_mesh() {
    // Inherited by every glomesh this test starts.
    std::env::set_var("LP_NUM_THREADS", "1");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("c.toml");
    std::fs::write(&config, "[train.train]\ncheckpoint_every = 20\n").unwrap();
    let images = fixture_images();
    let args = |run: &Path| -> Vec<String> {
        [
            "reconstruct",
            images.to_str().unwrap(),
            "--output",
            run.to_str().unwrap(),
            "--quality",
            "preview",
            "--steps",
            "160",
            "--config",
            config.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let whole = dir.path().join("whole");
    let a = args(&whole);
    let out = glomesh(&a.iter().map(String::as_str).collect::<Vec<_>>(), None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let killed = dir.path().join("killed");
    for stage in ["01-features", "02-sfm"] {
        copy_tree(&whole.join(stage), &killed.join(stage));
    }
    let runtime = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args(&killed))
        .env("XDG_RUNTIME_DIR", runtime.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = killed.join("03-train/checkpoints/latest.ckpt");
    let start = std::time::Instant::now();
    while !checkpoint.exists() {
        assert!(
            start.elapsed().as_secs() < 120,
            "no checkpoint within 2 minutes"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before a checkpoint"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("mesh.obj").exists());
    let b = args(&killed);
    let again = glomesh(&b.iter().map(String::as_str).collect::<Vec<_>>(), None);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(stdout.matches("done before").count(), 2, "{stdout}");
    let metrics = std::fs::read_to_string(killed.join("03-train/metrics.json")).unwrap();
    assert!(
        !metrics.contains("\"resumed_from_step\": null"),
        "training did not resume"
    );
    assert_eq!(
        std::fs::read(killed.join("mesh.obj")).unwrap(),
        std::fs::read(whole.join("mesh.obj")).unwrap(),
        "the resumed run's mesh differs"
    );
}
