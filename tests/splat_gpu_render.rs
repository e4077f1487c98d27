//! The whole GPU renderer (projection → tiles → rasterizer, and back) against the f64
//! reference end to end: random scenes and the garden-mini fixture (real points and cameras).
//!
//! The kernel tests (splat_gpu_project.rs, splat_gpu_raster.rs) compare each stage exactly,
//! excluding pixels at a cut explicitly. Here the GPU projects in f32, so a Gaussian within
//! f32 rounding of a cut may flip for a pixel: the image tests bound the share of pixels that
//! differ visibly (and the mean error), the gradient tests the relative error per group.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::io::colmap_model::read_model;
use glomesh::splat::gpu::raster::AtomicsMode;
use glomesh::splat::gpu::renderer::GpuRenderer;
use glomesh::splat::init::{gaussians_from_points, InitOptions};
use glomesh::splat::reference::{self, OutputGrads, Pinhole, RenderOptions, SceneGrads};
use glomesh::splat::render_views::pinhole_from_camera;
use glomesh::splat::Gaussians;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

fn random_scene(rng: &mut ChaCha8Rng, n: usize, camera: &Pinhole) -> (Gaussians, Isometry3<f64>) {
    let cam_from_world = Isometry3::new(
        Vector3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3), 0.2),
        Vector3::new(
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
            rng.gen_range(-0.3..0.3),
        ),
    );
    let world_from_cam = cam_from_world.inverse();
    let mut g = Gaussians::empty(2);
    for _ in 0..n {
        let z = rng.gen_range(2.0..6.0);
        let u = rng.gen_range(-5.0..camera.width as f64 + 5.0);
        let v = rng.gen_range(-5.0..camera.height as f64 + 5.0);
        let mean_cam = Vector3::new(
            (u - camera.cx) / camera.fx * z,
            (v - camera.cy) / camera.fy * z,
            z,
        );
        let px: f64 = rng.gen_range(0.8..5.0);
        let mut s = || (px * z / camera.fx * rng.gen_range(0.3..1.5)).ln();
        let log_scale = Vector3::new(s(), s(), s());
        let mut sh = [[0.0; 3]; 16];
        for coeff in sh.iter_mut().take(9) {
            *coeff = [0, 1, 2].map(|_| rng.gen_range(-0.4..0.4));
        }
        g.push(
            (world_from_cam * Point3::from(mean_cam)).coords,
            log_scale,
            [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            ],
            rng.gen_range(-1.5..3.0),
            sh,
        );
    }
    (g, cam_from_world)
}

/// Share of pixels whose RGB differs by more than 1e-3, and the mean absolute difference, of
/// every output.
fn image_agreement(gpu: &reference::RenderOutput, cpu: &reference::RenderOutput) -> (f64, f64) {
    let n = cpu.rgb.len();
    let mut differing = 0;
    let mut sum = 0.0;
    for i in 0..n {
        let mut worst: f64 = 0.0;
        for c in 0..3 {
            worst = worst.max((gpu.rgb[i][c] - cpu.rgb[i][c]).abs());
            sum += (gpu.normal[i][c] - cpu.normal[i][c]).abs();
        }
        sum += (gpu.alpha[i] - cpu.alpha[i]).abs();
        sum +=
            (gpu.expected_depth[i] - cpu.expected_depth[i]).abs() / cpu.expected_depth[i].max(1.0);
        if worst > 1e-3 {
            differing += 1;
        }
        sum += worst;
    }
    (differing as f64 / n as f64, sum / n as f64)
}

fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let norm: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / norm.max(1e-30)
}

fn flat_groups(g: &SceneGrads) -> [(&'static str, Vec<f64>); 6] {
    [
        (
            "means",
            g.means.iter().flat_map(|v| v.iter().copied()).collect(),
        ),
        (
            "log_scales",
            g.log_scales
                .iter()
                .flat_map(|v| v.iter().copied())
                .collect(),
        ),
        ("quats", g.quats.iter().flatten().copied().collect()),
        ("opacity", g.opacity_logits.clone()),
        ("sh", g.sh.iter().flatten().flatten().copied().collect()),
        ("pose", g.cam_from_world.to_vec()),
    ]
}

fn random_cotangents(rng: &mut ChaCha8Rng, w: usize, h: usize) -> OutputGrads {
    let mut g = OutputGrads::zeros(w, h);
    for i in 0..w * h {
        g.rgb[i] = [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0));
        g.alpha[i] = rng.gen_range(-1.0..1.0);
        g.expected_depth[i] = rng.gen_range(-0.3..0.3);
        g.median_depth[i] = rng.gen_range(-0.3..0.3);
        g.normal[i] = [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0));
    }
    g
}

#[allow(clippy::too_many_arguments)]
fn check_scene(
    ctx: &GpuContext,
    renderer: &mut GpuRenderer,
    g: &Gaussians,
    pose: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
    rng: &mut ChaCha8Rng,
    label: &str,
) {
    let cpu = reference::render(g, pose, camera, options).expect("reference");
    let gpu = renderer
        .render(ctx, g, pose, camera, options)
        .expect("gpu render");
    let (differing, mean_abs) = image_agreement(&gpu, &cpu);
    let covered = cpu.alpha.iter().filter(|&&a| a > 0.1).count() as f64 / cpu.alpha.len() as f64;
    println!("{label}: {differing:.5} of pixels differ > 1e-3, mean |Δ| {mean_abs:.2e}, coverage {covered:.2}");
    assert!(
        covered > 0.2,
        "{label}: scene must cover the image ({covered})"
    );
    assert!(differing < 0.003, "{label}: {differing} of pixels differ");
    assert!(mean_abs < 2e-4, "{label}: mean |Δ| {mean_abs}");

    let cot = random_cotangents(rng, camera.width, camera.height);
    let cpu_grads = reference::render_backward(g, pose, camera, options, &cot).expect("ref grads");
    let gpu_grads = renderer
        .render_backward(ctx, g, pose, camera, options, &cot)
        .expect("gpu grads");
    for ((name, a), (_, b)) in flat_groups(&gpu_grads)
        .iter()
        .zip(flat_groups(&cpu_grads).iter())
    {
        let e = relative_error(a, b);
        println!("{label}: {name} relative error {e:.2e}");
        assert!(e < 1e-3, "{label}: {name} gradient relative error {e}");
    }
}

#[test]
fn random_scenes_match_the_reference_end_to_end() {
    let ctx = context();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (k, (w, h, n)) in [(64usize, 48usize, 300usize), (37, 29, 150), (50, 17, 200)]
        .into_iter()
        .enumerate()
    {
        let camera = Pinhole {
            fx: 60.0,
            fy: 62.0,
            cx: w as f64 / 2.0 + 0.4,
            cy: h as f64 / 2.0 - 0.3,
            width: w,
            height: h,
        };
        let (g, pose) = random_scene(&mut rng, n, &camera);
        let mut options = RenderOptions::default();
        if k == 1 {
            options.antialiased = true;
            options.background = [0.2, 0.5, 1.0];
        }
        for atomics in [AtomicsMode::best_for(&ctx), AtomicsMode::CompareExchange] {
            let mut renderer = GpuRenderer::with_atomics(&ctx, atomics).expect("renderer");
            check_scene(
                &ctx,
                &mut renderer,
                &g,
                &pose,
                &camera,
                &options,
                &mut rng,
                &format!("{w}x{h} {atomics:?}"),
            );
        }
    }
}

#[test]
fn garden_points_and_cameras_match_the_reference() {
    let ctx = context();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/garden-mini/sparse");
    let model = read_model(dir).expect("garden-mini model");
    let points: Vec<Vector3<f64>> = model.points.values().map(|p| p.xyz).collect();
    // Colours kept off 0: a black point's SH colour sits exactly at the max(·, 0) clamp, where
    // f32 and f64 rounding pick different sides (a cut like the others, but per Gaussian).
    let colors: Vec<[f64; 3]> = model
        .points
        .values()
        .map(|p| p.rgb.map(|c| (c as f64 / 255.0).clamp(0.02, 1.0)))
        .collect();
    let mut g = gaussians_from_points(&points, &colors, &InitOptions::default()).expect("init");
    // Opaque enough that compositing stops early in places (the transmittance rule matters).
    for logit in &mut g.opacity_logits {
        *logit = 1.5;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut renderer = GpuRenderer::new(&ctx).expect("renderer");
    // A few garden points lie within 0.05 of a camera (scene depths are 1–5): their footprints
    // span thousands of pixels and Σ2D ~ 1e7 px², where f32 keeps too few digits for a 1e-3
    // gradient comparison. The near plane at 0.1 culls them on both sides.
    let options = RenderOptions {
        near: 0.1,
        ..Default::default()
    };
    // Two of the three cameras keep the test short; both are the real 1/4-size intrinsics.
    for image in model.images.values().take(2) {
        let camera = pinhole_from_camera(&model.cameras[&image.camera_id]).expect("pinhole");
        check_scene(
            &ctx,
            &mut renderer,
            &g,
            &image.cam_from_world,
            &camera,
            &options,
            &mut rng,
            &image.name,
        );
    }
}

#[test]
fn degenerate_inputs_render_without_poisoning() {
    let ctx = context();
    let mut renderer = GpuRenderer::new(&ctx).expect("renderer");
    let options = RenderOptions {
        background: [0.25, 0.5, 0.75],
        ..Default::default()
    };
    // Zero Gaussians, a 1×1 image: background only.
    let one = Pinhole {
        fx: 10.0,
        fy: 10.0,
        cx: 0.5,
        cy: 0.5,
        width: 1,
        height: 1,
    };
    let empty = Gaussians::empty(0);
    let out = renderer
        .render(&ctx, &empty, &Isometry3::identity(), &one, &options)
        .expect("empty");
    assert_eq!(out.rgb, vec![[0.25, 0.5, 0.75]]);
    assert_eq!(out.alpha, vec![0.0]);

    // A NaN Gaussian, one behind the camera and one at it, beside a good one: the image equals
    // the good one's alone.
    let camera = Pinhole {
        fx: 30.0,
        fy: 30.0,
        cx: 10.5,
        cy: 8.0,
        width: 21,
        height: 17,
    };
    let mut good = Gaussians::empty(0);
    good.push(
        Vector3::new(0.0, 0.0, 3.0),
        Vector3::from_element(-1.5),
        [1.0, 0.0, 0.0, 0.0],
        2.0,
        [[0.3; 3]; 16],
    );
    let mut bad = good.clone();
    bad.push(
        Vector3::new(f64::NAN, 0.0, 3.0),
        Vector3::from_element(-1.0),
        [1.0, 0.0, 0.0, 0.0],
        2.0,
        [[0.3; 3]; 16],
    );
    bad.push(
        Vector3::new(0.0, 0.0, -2.0),
        Vector3::from_element(0.0),
        [1.0, 0.0, 0.0, 0.0],
        5.0,
        [[0.3; 3]; 16],
    );
    bad.push(
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::from_element(0.0),
        [1.0, 0.0, 0.0, 0.0],
        5.0,
        [[0.3; 3]; 16],
    );
    bad.push(
        Vector3::new(0.1, 0.0, 3.0),
        Vector3::from_element(-2.0),
        [0.0, 0.0, 0.0, 0.0],
        5.0,
        [[0.3; 3]; 16],
    );
    bad.push(
        Vector3::new(0.1, 0.0, 3.0),
        Vector3::from_element(-2.0),
        [1.0, 0.0, 0.0, 0.0],
        f64::INFINITY,
        [[0.3; 3]; 16],
    );
    let pose = Isometry3::identity();
    let a = renderer
        .render(&ctx, &good, &pose, &camera, &options)
        .expect("good");
    let b = renderer
        .render(&ctx, &bad, &pose, &camera, &options)
        .expect("bad");
    assert_eq!(a, b, "culled Gaussians must not change any pixel");
    assert!(a.alpha.iter().cloned().fold(0.0, f64::max) > 0.5);
    let cot = random_cotangents(&mut ChaCha8Rng::seed_from_u64(3), 21, 17);
    let grads = renderer
        .render_backward(&ctx, &bad, &pose, &camera, &options, &cot)
        .expect("grads");
    for i in 1..bad.len() {
        assert_eq!(
            grads.means[i],
            Vector3::zeros(),
            "culled Gaussian {i} gets no gradient"
        );
    }
    assert!(grads.cam_from_world.iter().all(|v| v.is_finite()));
    assert!(grads.means[0].norm() > 0.0);

    // A non-finite pose is an error, not a picture.
    let nan_pose = Isometry3::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros());
    assert!(renderer
        .render(&ctx, &good, &nan_pose, &camera, &options)
        .is_err());
}
