//! Our Rust Delaunay against CGAL's on the same seeded random points, in the same run (a
//! measurement, not a test). `cargo test --bench delaunay` runs it in the dev profile (deps at
//! opt-level 2, this crate at 1, CGAL's C++ at -O2); set GLOMESH_BENCH_SIZES=100000,1000000 to
//! choose the sizes and GLOMESH_BENCH_REPS (default 3) the repetitions: ours and CGAL alternate and
//! the table shows each one's fastest run (the machine is shared; the minimum is the least noisy).

use glomesh::mesh::delaunay::{
    delaunay_rust_with_stats, CgalBackend, RustDelaunayOptions, Tetrahedralizer,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// CPU seconds this process has run so far (Linux /proc/self/schedstat): the machine is shared, so
/// wall time alone overstates the cost. NaN where unavailable.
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
    let reps: usize = std::env::var("GLOMESH_BENCH_REPS")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(3)
        .max(1);
    println!("Delaunay of uniform points in [0,1)^3 (ChaCha8 seed 1): ours vs CGAL, same run");
    println!(
        "{:>9} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>9} {:>8} {:>7}",
        "points",
        "ours wall",
        "ours cpu",
        "cgal wall",
        "cgal cpu",
        "cpu o/c",
        "tets/pt",
        "same cnt",
        "sort s",
        "walk/pt"
    );
    for &n in &sizes {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let points: Vec<[f64; 3]> = (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();

        let (mut ours_wall, mut ours_cpu) = (f64::INFINITY, f64::INFINITY);
        let (mut cgal_wall, mut cgal_cpu) = (f64::INFINITY, f64::INFINITY);
        let mut results = None;
        for _ in 0..reps {
            let (start, cpu_start) = (Instant::now(), cpu_seconds());
            let ours = delaunay_rust_with_stats(&points, &RustDelaunayOptions::default());
            ours_wall = ours_wall.min(start.elapsed().as_secs_f64());
            ours_cpu = ours_cpu.min(cpu_seconds() - cpu_start);
            let (start, cpu_start) = (Instant::now(), cpu_seconds());
            let cgal = CgalBackend.tetrahedralize(&points);
            cgal_wall = cgal_wall.min(start.elapsed().as_secs_f64());
            cgal_cpu = cgal_cpu.min(cpu_seconds() - cpu_start);
            results = Some((ours, cgal));
        }
        let ((ours, stats), cgal) = match results {
            Some((Ok(o), Ok(c))) => (o, c),
            Some((o, c)) => {
                eprintln!("{n} points: ours {:?}, CGAL {:?}", o.err(), c.err());
                continue;
            }
            None => continue,
        };

        println!(
            "{n:>9} {ours_wall:>9.3} {ours_cpu:>8.3} {cgal_wall:>9.3} {cgal_cpu:>8.3} {:>7.2} {:>7.3} {:>9} {:>8.3} {:>7.2}",
            ours_cpu / cgal_cpu,
            ours.tets.len() as f64 / n as f64,
            ours.tets.len() == cgal.tets.len(),
            stats.order_seconds,
            stats.walk_steps as f64 / n as f64,
        );
        println!("           ours: {stats:?}");
    }
}
