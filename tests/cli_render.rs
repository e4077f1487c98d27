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

/// Every file of `dir` (name → bytes).
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| {
            let e = e.expect("entry");
            let bytes = std::fs::read(e.path()).expect("read");
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    files.sort();
    files
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// garden-mini's text model with its third image renamed `name`.
fn garden_with_third_image(dir: &Path, name: &str) -> PathBuf {
    let model = dir.join(format!("model-{}", name.len()));
    std::fs::create_dir_all(&model).expect("model dir");
    for file in ["cameras.txt", "images.txt", "points3D.txt"] {
        let text = std::fs::read_to_string(fixture("garden-mini/sparse").join(file)).expect("read");
        let text = text.replace(" garden_02.png", &format!(" {name}"));
        std::fs::write(model.join(file), text).expect("write");
    }
    model
}

fn render(model: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "render",
        "--cpu",
        "--near",
        "0.5",
        "--model",
        model.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend(extra);
    glomesh(&args)
}

fn one_error_line(result: &Output) -> String {
    let stderr = String::from_utf8_lossy(&result.stderr).into_owned();
    assert_eq!(result.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    stderr
}

/// `--out DIR` is all or none: a failure at the third view (its PNG's name is too long for the
/// file system) leaves the previous DIR byte-identical and no temp beside it; a success
/// replaces DIR as a whole; a DIR holding a user's file, or two images that would write one
/// PNG, are refused before anything is rendered.
#[test]
fn out_dir_is_replaced_all_or_none() {
    let root = tempfile::tempdir().expect("temp dir");
    let renders = root.path().join("renders");
    std::fs::create_dir(&renders).expect("renders");
    let out = renders.join("out");
    let garden = fixture("garden-mini/sparse");
    let first = render(&garden, &out, &[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let previous = snapshot(&out);
    assert_eq!(names(&out).len(), 3);

    let long = format!("{}.png", "x".repeat(300));
    let bad = garden_with_third_image(root.path(), &long);
    let stderr = one_error_line(&render(&bad, &out, &["--depth"]));
    assert!(stderr.contains("File name too long"), "{stderr}");
    assert_eq!(snapshot(&out), previous, "the previous DIR changed");
    assert_eq!(names(&renders), ["out"], "a temp was left");

    let second = render(&garden, &out, &["--depth"]);
    assert!(second.status.success());
    assert_eq!(names(&out).len(), 6);
    assert_eq!(names(&renders), ["out"]);

    let replaced = snapshot(&out);
    std::fs::write(out.join("notes.txt"), b"mine").expect("write");
    let stderr = one_error_line(&render(&garden, &out, &[]));
    assert!(stderr.contains("holds notes.txt"), "{stderr}");
    std::fs::remove_file(out.join("notes.txt")).expect("remove");
    assert_eq!(snapshot(&out), replaced);

    let clash = garden_with_third_image(root.path(), "garden_00.jpg");
    let stderr = one_error_line(&render(&clash, &out, &[]));
    assert!(
        stderr.contains("garden_00.png and garden_00.jpg would both be written as garden_00.png"),
        "{stderr}"
    );
    assert_eq!(snapshot(&out), replaced);
    assert_eq!(names(&renders), ["out"]);
}

/// A renderer that fails at its second frame.
struct FailsSecond(u32);

impl glomesh::splat::render_views::FrameRenderer for FailsSecond {
    fn name(&self) -> String {
        "fails at the second frame".to_string()
    }

    fn render_frame(
        &mut self,
        gaussians: &glomesh::splat::Gaussians,
        cam_from_world: &nalgebra::Isometry3<f64>,
        camera: &glomesh::splat::camera::Pinhole,
        options: &glomesh::splat::camera::RenderOptions,
    ) -> Result<glomesh::splat::reference::RenderOutput, Box<dyn std::error::Error + Send + Sync>>
    {
        self.0 += 1;
        if self.0 == 2 {
            return Err("device lost".into());
        }
        glomesh::splat::render_views::CpuReference.render_frame(
            gaussians,
            cam_from_world,
            camera,
            options,
        )
    }
}

#[test]
fn a_frame_failing_mid_way_leaves_the_previous_out_dir() {
    use glomesh::splat::render_views::{render_views, RenderViewsOptions};
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("out");
    std::fs::create_dir(&out).expect("out");
    std::fs::write(out.join("old.png"), b"previous").expect("write");
    let model =
        glomesh::io::colmap_model::read_model(fixture("garden-mini/sparse")).expect("model");
    let gaussians =
        glomesh::splat::init::initial_gaussians(&model, &Default::default()).expect("init");
    let mut options = RenderViewsOptions::default();
    options.render.near = 0.5;
    let error = render_views(&gaussians, &model, &out, &options, &mut FailsSecond(0))
        .expect_err("the second frame fails");
    assert_eq!(
        error.to_string(),
        "rendering image garden_01.png: device lost"
    );
    assert_eq!(names(root.path()), ["out"]);
    assert_eq!(
        snapshot(&out),
        [("old.png".to_string(), b"previous".to_vec())]
    );
    let views = render_views(&gaussians, &model, &out, &options, &mut FailsSecond(2))
        .expect("no failure from the third frame on");
    assert_eq!(views.len(), 3);
    assert_eq!(views[0].files, [out.join("garden_00.png")]);
    assert_eq!(
        names(&out),
        ["garden_00.png", "garden_01.png", "garden_02.png"]
    );
    assert_eq!(names(root.path()), ["out"]);
}
