//! Measurements for reports (timings are never asserted in tests):
//! `cargo run --example mesh_bench -- [MESH...]` prints marching-tets throughput on a jittered
//! Kuhn grid (sphere SDF), then the quality report of each mesh given.

use std::time::Instant;

use glomesh::mesh::grid::kuhn_grid;
use glomesh::mesh::{
    marching_tets, quality_report, read_mesh, MarchingTetsOptions, QualityOptions,
};

fn main() {
    for cells in [40usize, 80] {
        let h = 2.0 / cells as f64;
        let g = kuhn_grid(cells, h, [-1.0; 3], 0.15, 1);
        let f: Vec<f64> = g
            .positions
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.7)
            .collect();
        // A gyroid with a period of 6 cells: a large share of the tets are crossed.
        let k = std::f64::consts::TAU / (6.0 * h);
        let gyroid: Vec<f64> = g
            .positions
            .iter()
            .map(|p| {
                let [x, y, z] = p.map(|c| c * k);
                x.sin() * y.cos() + y.sin() * z.cos() + z.sin() * x.cos()
            })
            .collect();
        let crossed = g
            .tets
            .iter()
            .filter(|t| {
                let n = t.iter().filter(|&&v| gyroid[v as usize] > 0.0).count();
                n > 0 && n < 4
            })
            .count();
        let t = Instant::now();
        if let Ok(out) = marching_tets(
            &g.positions,
            &gyroid,
            &g.tets,
            &MarchingTetsOptions::default(),
        ) {
            let s = t.elapsed().as_secs_f64();
            println!(
                "marching tets (gyroid, {:.0}% of tets crossed): {} tets → {} faces in {s:.3} s = {:.2} M tets/s",
                100.0 * crossed as f64 / g.tets.len() as f64,
                g.tets.len(),
                out.mesh.faces.len(),
                g.tets.len() as f64 / s / 1e6
            );
        }
        let opts = MarchingTetsOptions {
            edge_filter_scales: Some(vec![h; g.positions.len()]),
        };
        for (name, o) in [
            ("no filter", MarchingTetsOptions::default()),
            ("edge filter", opts),
        ] {
            let t = Instant::now();
            let reps = 3;
            let mut faces = 0;
            for _ in 0..reps {
                match marching_tets(&g.positions, &f, &g.tets, &o) {
                    Ok(out) => faces = out.mesh.faces.len(),
                    Err(e) => {
                        eprintln!("marching tets: {e}");
                        return;
                    }
                }
            }
            let s = t.elapsed().as_secs_f64() / reps as f64;
            println!(
                "marching tets ({name}): {} tets, {} pivots → {faces} faces in {:.3} s = {:.2} M tets/s",
                g.tets.len(),
                g.positions.len(),
                s,
                g.tets.len() as f64 / s / 1e6
            );
        }
    }
    for path in std::env::args().skip(1) {
        let t = Instant::now();
        match read_mesh(&path) {
            Ok(mesh) => {
                let read_s = t.elapsed().as_secs_f64();
                let t = Instant::now();
                let r = quality_report(&mesh, &QualityOptions::default());
                let q_s = t.elapsed().as_secs_f64();
                println!("{path}: read {read_s:.3} s, report {q_s:.3} s");
                println!("{}", serde_json::to_string(&r).unwrap_or_default());
            }
            Err(e) => eprintln!("{e}"),
        }
    }
}
