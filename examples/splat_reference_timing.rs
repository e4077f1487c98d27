//! Timings of the CPU splatting pieces (dev profile): the f64 reference renderer forward and
//! backward, 3DGS PLY write/read, and the nearest-neighbour scale initialization.
//!
//! `cargo run --example splat_reference_timing -- [gaussians] [width] [height] [points]`
//! (defaults 500 64 48 100000).

use std::time::Instant;

use glomesh::splat::init::{gaussians_from_points, InitOptions};
use glomesh::splat::ply::{read_ply, write_ply};
use glomesh::splat::reference::{render, render_backward, OutputGrads, Pinhole, RenderOptions};
use glomesh::splat::Gaussians;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let arg = |i: usize, default: usize| args.get(i).copied().unwrap_or(default);
    let (n, width, height, n_points) = (arg(0, 500), arg(1, 64), arg(2, 48), arg(3, 100_000));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);

    let cam = Pinhole {
        fx: width as f64,
        fy: width as f64,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        width,
        height,
    };
    let mut g = Gaussians::empty(3);
    for _ in 0..n {
        let z: f64 = rng.gen_range(2.0..6.0);
        let mean = Vector3::new(
            rng.gen_range(-0.5..0.5) * z,
            rng.gen_range(-0.4..0.4) * z,
            z,
        );
        let ls = Vector3::from_fn(|_, _| rng.gen_range(-4.0..-2.5));
        let q = [rng.gen(), rng.gen(), rng.gen(), rng.gen()];
        let mut sh = [[0.0; 3]; 16];
        for c in sh.iter_mut() {
            *c = [
                rng.gen_range(-0.2..0.2),
                rng.gen_range(-0.2..0.2),
                rng.gen_range(-0.2..0.2),
            ];
        }
        g.push(mean, ls, q, rng.gen_range(-2.0..3.0), sh);
    }
    let opts = RenderOptions::default();
    let pose = Isometry3::identity();
    let t = Instant::now();
    let out = render(&g, &pose, &cam, &opts)?;
    let forward = t.elapsed();
    let mut cot = OutputGrads::zeros(width, height);
    cot.rgb.iter_mut().for_each(|c| *c = [1.0, 0.5, 0.25]);
    cot.expected_depth.iter_mut().for_each(|d| *d = 0.1);
    let t = Instant::now();
    let grads = render_backward(&g, &pose, &cam, &opts, &cot)?;
    let backward = t.elapsed();
    let covered = out.alpha.iter().filter(|&&a| a > 0.0).count();
    println!(
        "reference: {n} Gaussians, {width}x{height} ({covered} px covered): forward {:.1} ms, \
         backward {:.1} ms (pose grad {:.3e})",
        forward.as_secs_f64() * 1e3,
        backward.as_secs_f64() * 1e3,
        grads
            .cam_from_world
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt()
    );

    let points: Vec<Vector3<f64>> = (0..n_points)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-10.0..10.0)))
        .collect();
    let colors = vec![[0.5, 0.5, 0.5]; n_points];
    let t = Instant::now();
    let scene = gaussians_from_points(&points, &colors, &InitOptions::default())?;
    let init = t.elapsed();
    let dir = std::env::temp_dir().join(format!("splat_timing_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("scene.ply");
    let t = Instant::now();
    write_ply(&path, &scene)?;
    let write = t.elapsed();
    let t = Instant::now();
    let back = read_ply(&path)?;
    let read = t.elapsed();
    let bytes = std::fs::metadata(&path)?.len();
    std::fs::remove_dir_all(&dir)?;
    println!(
        "init {n_points} points: {:.0} ms; PLY degree 3 ({:.1} MB): write {:.0} ms, read {:.0} ms ({} Gaussians)",
        init.as_secs_f64() * 1e3,
        bytes as f64 / 1e6,
        write.as_secs_f64() * 1e3,
        read.as_secs_f64() * 1e3,
        back.len()
    );
    Ok(())
}
