//! Mesh rasterizer benchmark: GPU forward (both visibility paths) and backward per frame beside
//! the f64 CPU reference, on jittered spheres of about 10k / 100k / 500k triangles filling a
//! 400×400 view, plus the cube (12 big triangles: the one-thread-per-triangle worst case).
//!
//! `cargo run --example mesh_raster_bench -- [--size PX] [--counts N,N,...] [--frames F]
//! [--gpu-only]`
//!
//! A GPU frame is one submission and one wait (`submit_and_wait`): the forward is the vertex
//! transform, visibility clear, rasterize pass(es) and resolve; the backward is the gradient
//! clear and the gather (`TriangleGather`) or the per-pixel scatter (`PixelAtomics`), with
//! random cotangents on every pixel already on the GPU. The mesh is
//! uploaded once, outside the timing (in training it is made on the GPU). Times are the median
//! of F frames after one warm-up frame. The CPU reference is single-threaded f64.

use std::time::Instant;

use glomesh::gpu::GpuContext;
use glomesh::mesh::raster::gpu::{
    BackwardMode, BackwardOptions, MeshCotangents, MeshRasterKernels, MeshView, UploadedMesh,
    Visibility,
};
use glomesh::mesh::raster::shapes::{cube, jittered_sphere};
use glomesh::mesh::raster::{rasterize, rasterize_backward, MeshRasterOptions, Pinhole};
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Args {
    size: usize,
    counts: Vec<usize>,
    frames: usize,
    gpu_only: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        size: 400,
        counts: vec![10_000, 100_000, 500_000],
        frames: 5,
        gpu_only: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--size" => args.size = value()?.parse().map_err(|e| format!("--size: {e}"))?,
            "--frames" => args.frames = value()?.parse().map_err(|e| format!("--frames: {e}"))?,
            "--counts" => {
                args.counts = value()?
                    .split(',')
                    .map(|c| c.trim().parse().map_err(|e| format!("--counts: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--gpu-only" => args.gpu_only = true,
            "--bench" => {}
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2] * 1e3
}

/// A jittered sphere with about `count` triangles (rings ≈ segments / 2).
fn sphere(count: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let segments = ((count as f64).sqrt()).round().max(3.0) as usize;
    let rings = (count / (2 * segments)).max(1) + 1;
    jittered_sphere([0.0; 3], 1.0, rings, segments, 0.03, 1)
}

/// A label, vertex positions and faces.
type NamedMesh = (String, Vec<[f64; 3]>, Vec<[u32; 3]>);

struct Row {
    name: String,
    faces: usize,
    gpu: [f64; 4],
    cpu: Option<[f64; 2]>,
    covered: f64,
}

fn time_gpu(
    ctx: &GpuContext,
    kernels: &MeshRasterKernels,
    mesh: &UploadedMesh,
    camera: &Pinhole,
    pose: &Isometry3<f64>,
    frames: usize,
) -> Result<([f64; 4], f64), Box<dyn std::error::Error>> {
    let options = MeshRasterOptions::default();
    let mut frame = kernels.frame(ctx);
    let pixels = camera.width * camera.height;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let gd: Vec<f32> = (0..pixels).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let gn: Vec<f32> = (0..4 * pixels).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let depth = ctx.storage_buffer_from_slice("bench gd", &gd, wgpu::BufferUsages::empty());
    let normal = ctx.storage_buffer_from_slice("bench gn", &gn, wgpu::BufferUsages::empty());
    let grads = ctx.storage_buffer_zeroed(
        "bench grads",
        12 * mesh.num_vertices as u64,
        wgpu::BufferUsages::empty(),
    );
    let mut out = [f64::NAN; 4];
    let modes = [Visibility::U64Atomic, Visibility::TwoPass32];
    for (slot, mode) in modes.into_iter().enumerate() {
        if mode == Visibility::U64Atomic && !ctx.features().u64_atomic_min_max {
            continue;
        }
        let mut samples = Vec::new();
        for _ in 0..=frames {
            let t = Instant::now();
            let mut encoder = ctx.encoder("bench forward");
            kernels.encode_forward(
                ctx,
                &mut encoder,
                &mut frame,
                mesh.buffers(),
                MeshView {
                    camera,
                    cam_from_world: pose,
                    options: &options,
                },
                mode,
            )?;
            ctx.submit_and_wait(encoder)?;
            samples.push(t.elapsed().as_secs_f64());
        }
        out[slot] = median_ms(samples.split_off(1));
    }
    let backward_modes = [BackwardMode::TriangleGather, BackwardMode::PixelAtomics];
    for (slot, mode) in backward_modes.into_iter().enumerate() {
        let variant = BackwardOptions {
            mode,
            ..BackwardOptions::best_for(ctx)
        };
        let mut samples = Vec::new();
        for _ in 0..=frames {
            let t = Instant::now();
            let mut encoder = ctx.encoder("bench backward");
            let cotangents = MeshCotangents {
                depth: &depth,
                normal: &normal,
            };
            kernels.encode_backward(
                ctx,
                &mut encoder,
                &frame,
                mesh.buffers(),
                cotangents,
                &grads,
                variant,
            )?;
            ctx.submit_and_wait(encoder)?;
            samples.push(t.elapsed().as_secs_f64());
        }
        out[2 + slot] = median_ms(samples.split_off(1));
    }
    let ids = ctx.read_buffer::<u32>(&frame.triangle, pixels as u64)?;
    let covered = ids.iter().filter(|&&t| t != u32::MAX).count() as f64 / pixels as f64;
    Ok((out, covered))
}

fn time_cpu(
    positions: &[[f64; 3]],
    faces: &[[u32; 3]],
    camera: &Pinhole,
    pose: &Isometry3<f64>,
) -> Result<[f64; 2], Box<dyn std::error::Error>> {
    let options = MeshRasterOptions::default();
    let t = Instant::now();
    let out = rasterize(positions, faces, camera, pose, &options)?;
    let forward = t.elapsed().as_secs_f64() * 1e3;
    let pixels = camera.width * camera.height;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let gd: Vec<f64> = (0..pixels).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let gn: Vec<[f64; 3]> = (0..pixels)
        .map(|_| [0; 3].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    let t = Instant::now();
    rasterize_backward(positions, faces, camera, pose, &out, &gd, &gn)?;
    Ok([forward, t.elapsed().as_secs_f64() * 1e3])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse_args()?;
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let ctx = GpuContext::new()?;
    let kernels = MeshRasterKernels::new(&ctx)?;
    let s = args.size as f64;
    let camera = Pinhole {
        fx: s,
        fy: s,
        cx: s / 2.0,
        cy: s / 2.0,
        width: args.size,
        height: args.size,
    };
    // The unit sphere at distance 2.6 spans about 0.8 of the view.
    let pose = Isometry3::new(Vector3::new(0.0, 0.0, 2.6), Vector3::new(0.3, 0.2, 0.0));
    let mut meshes: Vec<NamedMesh> = args
        .counts
        .iter()
        .map(|&n| {
            let (p, f) = sphere(n);
            (format!("sphere {}", f.len()), p, f)
        })
        .collect();
    let (cube_p, cube_f) = cube([0.0; 3], 0.8);
    meshes.push(("cube (12 big)".to_string(), cube_p, cube_f));
    let mut rows = Vec::new();
    for (name, positions, faces) in meshes {
        let mesh = UploadedMesh::new(&ctx, &positions, &faces)?;
        let (gpu, covered) = time_gpu(&ctx, &kernels, &mesh, &camera, &pose, args.frames)?;
        let cpu = if args.gpu_only {
            None
        } else {
            Some(time_cpu(&positions, &faces, &camera, &pose)?)
        };
        rows.push(Row {
            name,
            faces: faces.len(),
            gpu,
            cpu,
            covered,
        });
    }
    print_table(&ctx, &args, &rows);
    Ok(())
}

fn print_table(ctx: &GpuContext, args: &Args, rows: &[Row]) {
    println!(
        "mesh raster, {}×{} px, adapter {:?}, median of {} frames",
        args.size,
        args.size,
        ctx.adapter_info().name,
        args.frames
    );
    println!(
        "| mesh | faces | covered | GPU fwd u64 ms | GPU fwd 2-pass ms | GPU bwd gather ms | GPU bwd per-pixel ms | GPU fwd Mtri/s | CPU fwd ms | CPU bwd ms | CPU fwd Mtri/s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in rows {
        let best = if r.gpu[0].is_nan() {
            r.gpu[1]
        } else {
            r.gpu[0]
        };
        let rate = |ms: f64| r.faces as f64 / (ms * 1e3);
        let (cf, cb, cr) = match r.cpu {
            Some([f, b]) => (
                format!("{f:.1}"),
                format!("{b:.1}"),
                format!("{:.2}", rate(f)),
            ),
            None => ("–".into(), "–".into(), "–".into()),
        };
        println!(
            "| {} | {} | {:.0}% | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {cf} | {cb} | {cr} |",
            r.name,
            r.faces,
            100.0 * r.covered,
            r.gpu[0],
            r.gpu[1],
            r.gpu[2],
            r.gpu[3],
            rate(best)
        );
    }
}
