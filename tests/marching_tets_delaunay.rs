//! Marching tetrahedra over CGAL's Delaunay tetrahedralization of random point clouds, on analytic
//! SDFs with known surfaces: the result must be a closed, manifold, consistently oriented surface
//! of the right topology (Euler characteristic), enclosing the analytic volume, with vertices on
//! the true surface up to the linear-interpolation error.
//!
//! Tolerances are stated relative to the mean point spacing h = (box volume / N)^(1/3). Along a
//! crossed edge of length L the SDF's linear interpolant misses the true root by at most about
//! L²·κ/8 (κ the surface curvature); Delaunay edges of random points are a few h long.

use glomesh::bridge::cgal::delaunay_3;
use glomesh::mesh::trimesh::{
    boundary_and_non_manifold_edges, connected_components, is_closed_and_oriented, unique_edges,
};
use glomesh::mesh::{marching_tets, MarchingTetsOptions, TriMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N_POINTS: usize = 20_000;

struct Case {
    name: &'static str,
    lo: [f64; 3],
    hi: [f64; 3],
    sdf: fn([f64; 3]) -> f64,
    volume: f64,
    euler: i64,
}

fn sphere(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0
}

const TORUS_R: f64 = 1.0;
const TORUS_A: f64 = 0.4;

fn torus(p: [f64; 3]) -> f64 {
    let q = (p[0] * p[0] + p[1] * p[1]).sqrt() - TORUS_R;
    (q * q + p[2] * p[2]).sqrt() - TORUS_A
}

struct Measured {
    mesh: TriMesh,
    spacing: f64,
}

fn run(case: &Case, seed: u64) -> Measured {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points: Vec<[f64; 3]> = (0..N_POINTS)
        .map(|_| [0, 1, 2].map(|c| rng.gen_range(case.lo[c]..case.hi[c])))
        .collect();
    let box_volume: f64 = (0..3).map(|c| case.hi[c] - case.lo[c]).product();
    let spacing = (box_volume / N_POINTS as f64).cbrt();
    let dt = delaunay_3(&points).expect("Delaunay of random points");
    assert_eq!(dt.is_valid, Some(true));
    let sdf: Vec<f64> = points.iter().map(|&p| (case.sdf)(p)).collect();
    let out = marching_tets(
        &points,
        &sdf,
        &dt.finite_tets,
        &MarchingTetsOptions::default(),
    )
    .expect("marching tets");
    Measured {
        mesh: out.mesh,
        spacing,
    }
}

fn check(case: &Case, seed: u64) {
    let Measured { mesh, spacing } = run(case, seed);
    let (nv, nf) = (mesh.positions.len(), mesh.faces.len());
    assert!(nf > 1000, "{}: only {nf} faces", case.name);
    assert_eq!(mesh.validate(), Ok(()));

    let (boundary, non_manifold) = boundary_and_non_manifold_edges(&mesh.faces);
    assert_eq!(
        (boundary, non_manifold),
        (0, 0),
        "{}: open or non-manifold",
        case.name
    );
    assert!(
        is_closed_and_oriented(&mesh.faces),
        "{}: orientation",
        case.name
    );
    assert_eq!(connected_components(nv, &mesh.faces), 1, "{}", case.name);
    let euler = nv as i64 - unique_edges(&mesh.faces).len() as i64 + nf as i64;
    assert_eq!(euler, case.euler, "{}: Euler characteristic", case.name);

    let volume = mesh.signed_volume();
    let rel = (volume - case.volume) / case.volume;
    let dist: Vec<f64> = mesh
        .positions
        .iter()
        .map(|&p| (case.sdf)(p).abs())
        .collect();
    let max_dist = dist.iter().cloned().fold(0.0, f64::max);
    let mean_dist = dist.iter().sum::<f64>() / dist.len() as f64;
    println!(
        "{} seed {seed}: {nv} vertices, {nf} faces, spacing h {spacing:.4}, volume {volume:.4} \
         vs {:.4} ({:+.2}%), |sdf| at vertices mean {:.4} h, max {:.4} h",
        case.name,
        case.volume,
        100.0 * rel,
        mean_dist / spacing,
        max_dist / spacing
    );
    // Outward orientation: the signed volume is positive and within 3% of the analytic one.
    assert!(
        rel.abs() < 0.03,
        "{}: volume {volume} vs {}",
        case.name,
        case.volume
    );
    assert!(
        max_dist < 0.25 * spacing,
        "{}: max |sdf| {max_dist}",
        case.name
    );
    assert!(
        mean_dist < 0.03 * spacing,
        "{}: mean |sdf| {mean_dist}",
        case.name
    );
}

#[test]
fn sphere_from_random_points_is_a_closed_sphere() {
    let case = Case {
        name: "sphere r=1",
        lo: [-1.5; 3],
        hi: [1.5; 3],
        sdf: sphere,
        volume: 4.0 / 3.0 * std::f64::consts::PI,
        euler: 2,
    };
    for seed in [1, 2] {
        check(&case, seed);
    }
}

#[test]
fn torus_from_random_points_is_a_closed_torus() {
    let case = Case {
        name: "torus R=1 a=0.4",
        lo: [-1.6, -1.6, -0.6],
        hi: [1.6, 1.6, 0.6],
        sdf: torus,
        volume: 2.0 * std::f64::consts::PI.powi(2) * TORUS_R * TORUS_A * TORUS_A,
        euler: 0,
    };
    for seed in [3, 4] {
        check(&case, seed);
    }
}
