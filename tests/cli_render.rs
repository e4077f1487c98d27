//! `glomesh render`: PNGs for every camera of a model, GPU against the CPU reference, and clear
//! errors for what it cannot render.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn glomesh(args: &[&str]) -> Output {
    let runtime = std::env::temp_dir();
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        // Mesa's lavapipe warns on stderr without it; the error-line checks need a clean stderr.
        .env("XDG_RUNTIME_DIR", runtime)
        .output()
        .expect("run glomesh")
}

fn rgb(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

#[test]
fn renders_every_camera_with_depth_and_normals_on_gpu_and_cpu() {
    let dir = tempfile::tempdir().expect("temp dir");
    let model = fixture("garden-mini/sparse");
    let model = model.to_str().expect("utf-8 path");
    let gpu_dir = dir.path().join("gpu");
    let cpu_dir = dir.path().join("cpu");
    for (out, extra) in [(&gpu_dir, None), (&cpu_dir, Some("--cpu"))] {
        let mut args = vec![
            "render",
            "--model",
            model,
            "--out",
            out.to_str().expect("utf-8"),
            "--depth",
            "--normals",
            "--near",
            "0.5",
        ];
        args.extend(extra);
        let result = glomesh(&args);
        assert!(
            result.status.success(),
            "{}",
            String::from_utf8_lossy(&result.stderr)
        );
    }
    for k in 0..3 {
        for suffix in ["png", "depth.png", "normal.png"] {
            let name = format!("garden_{k:02}.{suffix}");
            let gpu = rgb(&gpu_dir.join(&name));
            let cpu = rgb(&cpu_dir.join(&name));
            assert_eq!(gpu.dimensions(), (162, 105), "{name}");
            // 8-bit images of an f32 and an f64 render: equal up to rounding at a level edge.
            let max_diff = gpu
                .as_raw()
                .iter()
                .zip(cpu.as_raw())
                .map(|(a, b)| a.abs_diff(*b))
                .max()
                .unwrap_or(0);
            assert!(
                max_diff <= 1,
                "{name}: GPU and CPU differ by {max_diff} levels"
            );
            if suffix != "normal.png" {
                // A real picture, not a flat fill (the isotropic init's normals are uniform).
                let first = gpu.get_pixel(0, 0);
                assert!(gpu.pixels().any(|p| p != first), "{name} is one colour");
            }
        }
    }
}

#[test]
fn distorted_cameras_and_missing_splats_are_clear_errors() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out");
    let out = out.to_str().expect("utf-8");
    let lund = fixture("lund-mini/sparse/0");
    let result = glomesh(&[
        "render",
        "--model",
        lund.to_str().expect("utf-8"),
        "--out",
        out,
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("undistort"), "{stderr}");
    assert!(
        !Path::new(out).exists(),
        "nothing is written before the check"
    );

    let garden = fixture("garden-mini/sparse");
    let missing = dir.path().join("none.ply");
    let result = glomesh(&[
        "render",
        "--splats",
        missing.to_str().expect("utf-8"),
        "--model",
        garden.to_str().expect("utf-8"),
        "--out",
        out,
    ]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(
        stderr.starts_with("error: ") && stderr.contains("none.ply"),
        "{stderr}"
    );
}
