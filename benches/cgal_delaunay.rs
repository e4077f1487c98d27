//! Timing of the CGAL Delaunay bridge on seeded random points in the unit cube (a measurement, not
//! a test). Run with the dev profile: `cargo test --bench cgal_delaunay` (the C++ is -O2 always).
//! Set GLOMESH_BENCH_SIZES=100000,1000000 to choose the sizes.

use glomesh::bridge::cgal::{delaunay_3_with, Delaunay3Options};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// CPU seconds this (single-threaded) process has run so far, from Linux's /proc/self/schedstat;
/// the machine is shared, so wall time alone overstates the cost. NaN where unavailable.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let sizes: Vec<usize> = std::env::var("GLOMESH_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![100_000, 1_000_000]);
    println!(
        "CGAL {} Delaunay_triangulation_3 (EPICK), uniform points in [0,1)^3, seed 1",
        glomesh::bridge::cgal::cgal_version()
    );
    println!(
        "{:>10} {:>9} {:>9} {:>13} {:>13} {:>12} {:>8}",
        "points", "wall (s)", "cpu (s)", "+valid wall", "+valid cpu", "finite tets", "tets/pt"
    );
    for &n in &sizes {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let points: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
        let (start, cpu_start) = (Instant::now(), cpu_seconds());
        let plain = match delaunay_3_with(&points, &Delaunay3Options { validate: false }) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{n} points: {e}");
                continue;
            }
        };
        let seconds = start.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - cpu_start;
        drop(plain);
        let (start, cpu_start) = (Instant::now(), cpu_seconds());
        let validated = match delaunay_3_with(&points, &Delaunay3Options { validate: true }) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{n} points: {e}");
                continue;
            }
        };
        let seconds_validated = start.elapsed().as_secs_f64();
        let cpu_validated = cpu_seconds() - cpu_start;
        let tets = validated.finite_tets.len();
        println!(
            "{n:>10} {seconds:>9.3} {cpu:>9.3} {seconds_validated:>13.3} {cpu_validated:>13.3} {tets:>12} {:>8.3}  valid={:?}",
            tets as f64 / n as f64,
            validated.is_valid
        );
    }
}
