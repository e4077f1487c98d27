//! Renderer benchmark: GPU forward and forward+backward per frame, syncs per frame and peak
//! memory, beside the f64 CPU reference on the same scene.
//!
//! `cargo bench --bench splat_render -- [--model DIR] [--camera K] [--synthetic N] [--frames F]
//! [--near Z]`
//!
//! Scenes: a COLMAP model's points as initial Gaussians (3DGS nearest-neighbour scales; default
//! `fixtures/garden-mini/sparse`; the full garden from `scripts/garden_to_colmap.py`), and, with
//! `--synthetic N`, N random Gaussians filling the view of the same camera. The CPU reference
//! composites every Gaussian at every pixel, so it is timed on the same scene and camera at 1/8
//! of the size and scaled by the pixel ratio (its cost is linear in pixels).

use std::time::Instant;

use glomesh::gpu::GpuContext;
use glomesh::io::colmap_model::read_model;
use glomesh::splat::gaussians::Gaussians;
use glomesh::splat::gpu::layout::{SceneArrays, SceneBuffers};
use glomesh::splat::gpu::renderer::GpuRenderer;
use glomesh::splat::init::{gaussians_from_points, InitOptions};
use glomesh::splat::reference::{self, OutputGrads, Pinhole, RenderOptions};
use glomesh::splat::render_views::pinhole_from_camera;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Args {
    model: String,
    camera: usize,
    synthetic: Option<usize>,
    frames: usize,
    near: f64,
}

fn parse_args() -> Args {
    let mut args = Args {
        model: "fixtures/garden-mini/sparse".to_string(),
        camera: 0,
        synthetic: None,
        frames: 5,
        near: 0.01,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().unwrap_or_default();
        match a.as_str() {
            "--model" => args.model = value(),
            "--camera" => args.camera = value().parse().unwrap_or(0),
            "--synthetic" => args.synthetic = value().parse().ok(),
            "--frames" => args.frames = value().parse().unwrap_or(5).max(1),
            "--near" => args.near = value().parse().unwrap_or(0.01),
            _ => {} // cargo passes --bench
        }
    }
    args
}

fn peak_rss_mib() -> f64 {
    glomesh::train::run::peak_rss_mib()
}

/// `n` Gaussians spread through the camera's view between depths 2 and 8, small and opaque
/// enough to overlap like a real scene.
fn synthetic_scene(n: usize, cam_from_world: &Isometry3<f64>, camera: &Pinhole) -> Gaussians {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let world_from_cam = cam_from_world.inverse();
    let mut g = Gaussians::empty(3);
    for _ in 0..n {
        let z = rng.gen_range(2.0..8.0);
        let u = rng.gen_range(0.0..camera.width as f64);
        let v = rng.gen_range(0.0..camera.height as f64);
        let p_cam = Vector3::new(
            (u - camera.cx) / camera.fx * z,
            (v - camera.cy) / camera.fy * z,
            z,
        );
        let mut sh = [[0.0; 3]; 16];
        for coeff in sh.iter_mut().take(16) {
            *coeff = [0, 1, 2].map(|_| rng.gen_range(-0.3..0.3));
        }
        g.push(
            world_from_cam * nalgebra::Point3::from(p_cam).coords,
            Vector3::from_fn(|_, _| rng.gen_range(-5.0..-3.0)),
            [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            ],
            rng.gen_range(-2.0..2.0),
            sh,
        );
    }
    g
}

fn main() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let args = parse_args();
    let model = read_model(&args.model).unwrap_or_else(|e| panic!("{}: {e}", args.model));
    let image = model
        .images
        .values()
        .nth(args.camera)
        .expect("camera index in range");
    let camera = pinhole_from_camera(&model.cameras[&image.camera_id]).expect("pinhole camera");
    let pose = image.cam_from_world;
    let gaussians = match args.synthetic {
        Some(n) => synthetic_scene(n, &pose, &camera),
        None => {
            let points: Vec<Vector3<f64>> = model.points.values().map(|p| p.xyz).collect();
            let colors: Vec<[f64; 3]> = model
                .points
                .values()
                .map(|p| p.rgb.map(|c| c as f64 / 255.0))
                .collect();
            gaussians_from_points(&points, &colors, &InitOptions::default()).expect("init")
        }
    };
    let options = RenderOptions {
        near: args.near,
        ..Default::default()
    };
    let ctx = GpuContext::new().expect("GPU adapter");
    println!(
        "scene: {} Gaussians (SH 3), {}×{} px, adapter {}",
        gaussians.len(),
        camera.width,
        camera.height,
        ctx.adapter_info().name
    );
    let rss_before = peak_rss_mib();
    let mut renderer = GpuRenderer::new(&ctx).expect("renderer");
    let scene = SceneBuffers::upload(
        &ctx,
        "bench scene",
        &SceneArrays::from_gaussians(&gaussians),
    );
    let grads = SceneBuffers::zeroed(&ctx, "bench grads", gaussians.len());
    let pixels = camera.width * camera.height;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let cot = glomesh::splat::gpu::layout::ImagesGpu {
        rgba: (0..pixels)
            .map(|_| [0, 1, 2, 3].map(|_| rng.gen_range(-1.0..1.0)))
            .collect(),
        depth: (0..pixels)
            .map(|_| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)])
            .collect(),
        normal: (0..pixels)
            .map(|_| [0, 1, 2, 3].map(|_| rng.gen_range(-1.0..1.0)))
            .collect(),
    };
    let none = wgpu::BufferUsages::empty();
    let rgba = ctx.storage_buffer_from_slice("cot rgba", &cot.rgba, none);
    let depth = ctx.storage_buffer_from_slice("cot depth", &cot.depth, none);
    let normal = ctx.storage_buffer_from_slice("cot normal", &cot.normal, none);

    let frame_forward = |renderer: &mut GpuRenderer| {
        renderer
            .forward(&ctx, &scene, gaussians.sh_degree, &pose, &camera, &options)
            .expect("forward");
        // Wait for the rasterizer: read one pixel's worth.
        ctx.submit_and_read::<f32>(ctx.encoder("wait"), &[(renderer.images().rgba, 4)])
            .expect("wait");
    };
    let frame_backward = |renderer: &mut GpuRenderer| {
        renderer
            .forward(&ctx, &scene, gaussians.sh_degree, &pose, &camera, &options)
            .expect("forward");
        let mut encoder = ctx.encoder("bench backward");
        renderer
            .encode_backward(
                &ctx,
                &mut encoder,
                &scene,
                glomesh::splat::gpu::raster::CotangentBuffers {
                    rgba: &rgba,
                    depth: &depth,
                    normal: &normal,
                },
                &grads,
            )
            .expect("backward");
        ctx.submit_and_read::<f32>(encoder, &[(renderer.pose_grad_buffer(), 6)])
            .expect("pose grad");
    };
    frame_forward(&mut renderer); // warm-up: pipelines, buffer growth
    frame_backward(&mut renderer);

    let time = |f: &dyn Fn(&mut GpuRenderer), renderer: &mut GpuRenderer| {
        let syncs = ctx.syncs();
        let start = Instant::now();
        for _ in 0..args.frames {
            f(renderer);
        }
        (
            start.elapsed().as_secs_f64() / args.frames as f64,
            (ctx.syncs() - syncs) as f64 / args.frames as f64,
        )
    };
    let (forward_s, forward_syncs) = time(&frame_forward, &mut renderer);
    let (backward_s, backward_syncs) = time(&frame_backward, &mut renderer);
    let rss_gpu = peak_rss_mib();

    // CPU reference at 1/8 size, scaled by the pixel ratio.
    let small = Pinhole {
        fx: camera.fx / 8.0,
        fy: camera.fy / 8.0,
        cx: camera.cx / 8.0,
        cy: camera.cy / 8.0,
        width: (camera.width / 8).max(1),
        height: (camera.height / 8).max(1),
    };
    let ratio = pixels as f64 / (small.width * small.height) as f64;
    let start = Instant::now();
    reference::render(&gaussians, &pose, &small, &options).expect("reference forward");
    let cpu_forward_s = start.elapsed().as_secs_f64() * ratio;
    let start = Instant::now();
    // render_backward composites each pixel again before its backward: forward + backward.
    let mut g = OutputGrads::zeros(small.width, small.height);
    for v in g.rgb.iter_mut() {
        *v = [1.0, -0.5, 0.25];
    }
    reference::render_backward(&gaussians, &pose, &small, &options, &g)
        .expect("reference backward");
    let cpu_backward_s = start.elapsed().as_secs_f64() * ratio;

    println!("| pass | GPU ms/frame | syncs/frame | CPU reference ms/frame (scaled from 1/8 size) | ratio |");
    println!("|---|---:|---:|---:|---:|");
    println!(
        "| forward | {:.1} | {:.0} | {:.0} | {:.0}× |",
        forward_s * 1e3,
        forward_syncs,
        cpu_forward_s * 1e3,
        cpu_forward_s / forward_s
    );
    println!(
        "| forward + backward | {:.1} | {:.0} | {:.0} | {:.0}× |",
        backward_s * 1e3,
        backward_syncs,
        cpu_backward_s * 1e3,
        cpu_backward_s / backward_s
    );
    println!(
        "peak RSS: {:.0} MiB before the renderer, {:.0} MiB after the GPU frames (lavapipe's \
         buffers are host memory)",
        rss_before, rss_gpu
    );
}
