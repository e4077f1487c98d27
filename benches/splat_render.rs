//! Renderer benchmark: GPU forward and forward+backward per frame, syncs per frame and peak
//! memory, beside the f64 CPU reference on the same scene.
//!
//! `cargo bench --bench splat_render -- [--model DIR] [--camera K] [--synthetic N] [--frames F]
//! [--near Z] [--cpu-scale S] [--sums direct|workgroup|subgroup] [--gpu-only]
//! [--rotate-per-frame RAD]`
//!
//! `--rotate-per-frame` turns the camera by RAD more about its x and y axes every frame, as
//! training does when it visits views and refines poses (a pose-keyed shader cache would show).
//!
//! Scenes: a COLMAP model's points as initial Gaussians (3DGS nearest-neighbour scales; default
//! `fixtures/garden-mini/sparse`; the full garden from `scripts/garden_to_colmap.py`), and, with
//! `--synthetic N`, N random Gaussians filling the view of the same camera.
//!
//! A GPU forward frame is what `glomesh render` does per view: forward (one sync, the
//! intersection count) and the read of all three images (one sync). A forward+backward frame is
//! a training step's renderer work: forward (one sync), backward with random cotangents of every
//! image and the read of the pose gradient (one sync); images and scene gradients stay on the GPU.
//!
//! The CPU reference composites every Gaussian at every pixel, so it is timed on the same scene
//! and camera at 1/S of the width and height (default S = 8): its per-Gaussian stages
//! (projection and depth sort; projection backward) are counted as measured, its per-pixel
//! stages (compositing; compositing backward, which composites again) scaled by the pixel ratio.

use std::time::Instant;

use glomesh::gpu::GpuContext;
use glomesh::io::colmap_model::read_model;
use glomesh::splat::gaussians::Gaussians;
use glomesh::splat::gpu::layout::{SceneArrays, SceneBuffers};
use glomesh::splat::gpu::raster::{AtomicsMode, BackwardSums};
use glomesh::splat::gpu::renderer::GpuRenderer;
use glomesh::splat::init::InitOptions;
use glomesh::splat::reference::{self, project, rasterize, OutputGrads, Pinhole, RenderOptions};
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
    cpu_scale: usize,
    /// Backward sums (`BackwardSums`); `None`: the adapter's best.
    sums: Option<String>,
    /// Skip the CPU reference.
    gpu_only: bool,
    /// Extra camera rotation per frame, radians (0: a fixed camera).
    rotate_per_frame: f64,
}

fn parse_args() -> Args {
    let mut args = Args {
        model: "fixtures/garden-mini/sparse".to_string(),
        camera: 0,
        synthetic: None,
        frames: 5,
        near: 0.01,
        cpu_scale: 8,
        sums: None,
        gpu_only: false,
        rotate_per_frame: 0.0,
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
            "--cpu-scale" => args.cpu_scale = value().parse().unwrap_or(8).max(1),
            "--sums" => args.sums = Some(value()),
            "--gpu-only" => args.gpu_only = true,
            "--rotate-per-frame" => args.rotate_per_frame = value().parse().unwrap_or(0.0),
            _ => {} // cargo passes --bench
        }
    }
    args
}

fn peak_rss_mib() -> f64 {
    glomesh::train::run::peak_rss_mib()
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".to_string())
}

fn ratio_text(r: f64) -> String {
    if r < 10.0 {
        format!("{r:.2}×")
    } else {
        format!("{r:.0}×")
    }
}

fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

fn random_grads(rng: &mut ChaCha8Rng, width: usize, height: usize) -> OutputGrads {
    let mut g = OutputGrads::zeros(width, height);
    let mut r = || rng.gen_range(-1.0..1.0);
    for k in 0..width * height {
        g.rgb[k] = [r(), r(), r()];
        g.alpha[k] = r();
        g.expected_depth[k] = r();
        g.median_depth[k] = r();
        g.normal[k] = [r(), r(), r()];
    }
    g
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
        None => glomesh::train::run::initial_gaussians(&model, &InitOptions::default())
            .expect("initial Gaussians from the model's points"),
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
    println!(
        "near {} · {} frames · load average before: {}",
        args.near,
        args.frames,
        load_average()
    );
    // The SH block (48 f32 per Gaussian) is the largest scene buffer; the projection binds it
    // as two ranges, each within the adapter's storage-binding limit (up to ~2× the limit in
    // all). Checked here so that a too-large scene stops with the renderer's own message.
    let sh_bytes = (gaussians.len() * glomesh::splat::gpu::layout::SH_STRIDE * 4) as u64;
    let binding_limit = ctx.limits().max_storage_buffer_binding_size;
    match glomesh::splat::gpu::project::choose_sh_split(
        gaussians.len(),
        None,
        ctx.limits().min_storage_buffer_offset_alignment,
        binding_limit,
    ) {
        Ok(split) => println!(
            "SH buffer {:.0} MiB (storage-binding limit {:.0} MiB): bound as Gaussians [0, {split}) \
             and [{split}, {})",
            mib(sh_bytes),
            mib(binding_limit),
            gaussians.len()
        ),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    }
    let rss_before = peak_rss_mib();
    let sums = match args.sums.as_deref() {
        None => BackwardSums::best_for(&ctx),
        Some("direct") => BackwardSums::Direct,
        Some("workgroup") => BackwardSums::Workgroup,
        Some("subgroup") => BackwardSums::Subgroup,
        Some(other) => {
            eprintln!("error: --sums {other:?}: expected direct, workgroup or subgroup");
            std::process::exit(2);
        }
    };
    let atomics = AtomicsMode::best_for(&ctx);
    println!("backward: {atomics:?} atomics, {sums:?} sums");
    let mut renderer = GpuRenderer::with_modes(&ctx, atomics, sums).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2);
    });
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

    let frames_done = std::cell::Cell::new(0u32);
    let next_pose = || {
        frames_done.set(frames_done.get() + 1);
        let angle = args.rotate_per_frame * f64::from(frames_done.get());
        Isometry3::rotation(Vector3::new(angle, angle, 0.0)) * pose
    };
    let frame_forward = |renderer: &mut GpuRenderer| {
        let pose = next_pose();
        renderer
            .forward(&ctx, &scene, gaussians.sh_degree, &pose, &camera, &options)
            .expect("forward");
        let images = renderer.read_images(&ctx).expect("read images");
        assert_eq!(images.rgba.len(), pixels);
    };
    let frame_backward = |renderer: &mut GpuRenderer| {
        let pose = next_pose();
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
    let load_gpu = load_average();
    let renderer_bytes = renderer.allocated_bytes();
    let scene_bytes: u64 = [&scene, &grads]
        .iter()
        .flat_map(|s| [&s.means, &s.log_scales, &s.quats, &s.opacity_logits, &s.sh])
        .map(|b| b.size())
        .sum();
    let cot_bytes = rgba.size() + depth.size() + normal.size();
    // The projected records alone are 80 bytes per Gaussian, the images 40 bytes per pixel.
    assert!(renderer_bytes >= (gaussians.len() * 80 + pixels * 40) as u64);

    if args.gpu_only {
        println!(
            "| pass | GPU ms/frame | syncs/frame |\n|---|---:|---:|\n| forward | {:.1} | {:.0} |\n\
             | forward + backward | {:.1} | {:.0} |",
            forward_s * 1e3,
            forward_syncs,
            backward_s * 1e3,
            backward_syncs
        );
        println!(
            "tile–Gaussian intersections: {}; peak RSS {rss_gpu:.0} MiB; load average after: \
             {load_gpu}",
            renderer.num_intersections()
        );
        return;
    }
    // CPU reference at 1/S size: per-Gaussian stages as measured, per-pixel stages scaled.
    let k = args.cpu_scale as f64;
    let small = Pinhole {
        fx: camera.fx / k,
        fy: camera.fy / k,
        cx: camera.cx / k,
        cy: camera.cy / k,
        width: (camera.width / args.cpu_scale).max(1),
        height: (camera.height / args.cpu_scale).max(1),
    };
    let ratio = pixels as f64 / (small.width * small.height) as f64;
    let start = Instant::now();
    let projected = project::project_all(&gaussians, &pose, &small, &options);
    let cpu_project_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let out = rasterize::rasterize(&projected, small.width, small.height, &options);
    let cpu_composite_s = start.elapsed().as_secs_f64();
    assert_eq!(out.rgb.len(), small.width * small.height);
    let cot_small = random_grads(&mut rng, small.width, small.height);
    let start = Instant::now();
    let pgrads =
        reference::rasterize_backward(&projected, small.width, small.height, &options, &cot_small)
            .expect("reference compositing backward");
    let cpu_composite_backward_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let mut pose_accum = project::PoseGradAccum::default();
    let mut grad_sum = 0.0;
    for (p, pg) in projected.iter().zip(&pgrads) {
        let g =
            project::project_backward(&gaussians, p, pg, &pose, &small, &options, &mut pose_accum);
        grad_sum += g.opacity_logit;
    }
    let cpu_project_backward_s = start.elapsed().as_secs_f64();
    assert!(grad_sum.is_finite());
    let cpu_forward_s = cpu_project_s + ratio * cpu_composite_s;
    let cpu_backward_s = cpu_project_s + ratio * cpu_composite_backward_s + cpu_project_backward_s;
    println!(
        "CPU reference at {}×{} px (1/{}), {} Gaussians projected: project {:.0} ms, composite \
         {:.0} ms, composite backward {:.0} ms, project backward {:.0} ms; per-pixel stages × {:.0}",
        small.width,
        small.height,
        args.cpu_scale,
        projected.len(),
        cpu_project_s * 1e3,
        cpu_composite_s * 1e3,
        cpu_composite_backward_s * 1e3,
        cpu_project_backward_s * 1e3,
        ratio
    );

    println!(
        "| pass | GPU ms/frame | syncs/frame | CPU reference ms/frame (from 1/{} size) | CPU/GPU |",
        args.cpu_scale
    );
    println!("|---|---:|---:|---:|---:|");
    println!(
        "| forward | {:.1} | {:.0} | {:.0} | {} |",
        forward_s * 1e3,
        forward_syncs,
        cpu_forward_s * 1e3,
        ratio_text(cpu_forward_s / forward_s)
    );
    println!(
        "| forward + backward | {:.1} | {:.0} | {:.0} | {} |",
        backward_s * 1e3,
        backward_syncs,
        cpu_backward_s * 1e3,
        ratio_text(cpu_backward_s / backward_s)
    );
    println!(
        "tile–Gaussian intersections: {}; GPU buffers: renderer {:.1} MiB, scene + its gradients \
         {:.1} MiB, cotangents {:.1} MiB",
        renderer.num_intersections(),
        mib(renderer_bytes),
        mib(scene_bytes),
        mib(cot_bytes)
    );
    println!(
        "peak RSS: {:.0} MiB before the renderer, {:.0} MiB after the GPU frames (lavapipe's \
         buffers are host memory); load average after the GPU frames: {}",
        rss_before, rss_gpu, load_gpu
    );
}
