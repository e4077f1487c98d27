//! Hole filling (`mesh::fill_holes`): a cube missing a side, a sphere missing a cap (closed,
//! consistently oriented, Euler characteristic 2 afterwards), loops over the edge limit left alone,
//! and loops skipped where no patch fits: a best-fit projection that overlaps itself, a chord
//! the mesh already has, a patch that would cross the surface.

mod support;

use glomesh::mesh::trimesh::{
    boundary_and_non_manifold_edges, is_closed_and_oriented, unique_edges,
};
use glomesh::mesh::{fill_holes, quality_report, QualityOptions, TriMesh};

fn cube() -> TriMesh {
    let positions: Vec<[f64; 3]> = (0..8)
        .map(|k| [(k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64])
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(positions, faces)
}

/// V − E + F over the vertices that faces use.
fn euler_characteristic(mesh: &TriMesh) -> i64 {
    let mut used = vec![false; mesh.positions.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let v = used.iter().filter(|&&u| u).count() as i64;
    v - unique_edges(&mesh.faces).len() as i64 + mesh.faces.len() as i64
}

#[test]
fn a_cube_missing_a_side_is_closed_with_outward_faces() {
    let full = cube();
    assert!((full.signed_volume() - 1.0).abs() < 1e-15);
    for side in 0..6 {
        let mut open = full.clone();
        open.faces.drain(2 * side..2 * side + 2);
        let (closed, stats) = fill_holes(&open, 8);
        assert_eq!(
            (stats.loops, stats.filled, stats.faces_added),
            (1, 1, 2),
            "side {side}"
        );
        assert!(is_closed_and_oriented(&closed.faces), "side {side}");
        assert!((closed.signed_volume() - 1.0).abs() < 1e-15, "side {side}");
        assert!((closed.area() - 6.0).abs() < 1e-12);
        assert_eq!(euler_characteristic(&closed), 2);
    }
}

/// The unit icosphere without the faces whose centroid has z > `z`.
fn sphere_without_cap(z: f64) -> (TriMesh, usize) {
    let mut mesh = support::icosphere(3);
    let before = mesh.faces.len();
    let positions = mesh.positions.clone();
    mesh.faces
        .retain(|f| f.iter().map(|&v| positions[v as usize][2]).sum::<f64>() / 3.0 <= z);
    let removed = before - mesh.faces.len();
    (mesh, removed)
}

#[test]
fn a_sphere_missing_a_cap_is_closed_again() {
    let (open, removed) = sphere_without_cap(0.85);
    assert!(removed > 10);
    let (boundary, _) = boundary_and_non_manifold_edges(&open.faces);
    assert!(boundary > 8, "{boundary}");
    let (closed, stats) = fill_holes(&open, 64);
    assert_eq!((stats.loops, stats.filled), (1, 1), "{stats:?}");
    // A disk bounded by b edges on its b vertices takes b − 2 triangles.
    assert_eq!(stats.faces_added, boundary - 2);
    let r = quality_report(&closed, &QualityOptions::default());
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (0, 0, 1)
    );
    assert_eq!(r.self_intersections.unwrap().pairs, 0);
    assert!(is_closed_and_oriented(&closed.faces));
    assert_eq!(euler_characteristic(&closed), 2);
    // The flat patch sits a little below the removed cap: the volume lies between the sphere's
    // with the cap cut off at the loop's height and the full polyhedron's.
    let full = support::icosphere(3).signed_volume();
    let v = closed.signed_volume();
    assert!(v > 0.97 * full && v < full, "{v} vs {full}");
}

#[test]
fn loops_longer_than_the_limit_are_left_open() {
    let (open, _) = sphere_without_cap(0.85);
    let (boundary, _) = boundary_and_non_manifold_edges(&open.faces);
    let (same, stats) = fill_holes(&open, boundary - 1);
    assert_eq!(same, open);
    assert_eq!(
        (stats.loops, stats.filled, stats.skipped_too_long),
        (1, 0, 1)
    );
    let (_, stats) = fill_holes(&open, boundary);
    assert_eq!(stats.filled, 1);
}

#[test]
fn a_loop_whose_projection_overlaps_itself_is_skipped() {
    // A band from a lifted figure-eight (x = cos t, y = sin t cos t, z = 0.3 sin t: its
    // least-squares plane is z = 0, where it crosses itself) up to a circle at z = 2.
    let n = 24;
    let mut positions = Vec::new();
    for i in 0..n {
        let t = std::f64::consts::TAU * i as f64 / n as f64;
        positions.push([t.cos(), t.sin() * t.cos(), 0.3 * t.sin()]);
    }
    for i in 0..n {
        let t = std::f64::consts::TAU * i as f64 / n as f64;
        positions.push([0.5 * t.cos(), 0.5 * t.sin(), 2.0]);
    }
    let mut faces = Vec::new();
    for i in 0..n as u32 {
        let j = (i + 1) % n as u32;
        let (pi, pj, qi, qj) = (i, j, i + n as u32, j + n as u32);
        faces.push([pi, pj, qj]);
        faces.push([pi, qj, qi]);
    }
    let band = TriMesh::new(positions, faces);
    let (filled, stats) = fill_holes(&band, 64);
    assert_eq!(stats.loops, 2);
    assert_eq!(
        (stats.filled, stats.skipped_self_overlapping),
        (1, 1),
        "{stats:?}"
    );
    assert_eq!(stats.faces_added, n - 2);
    let (boundary, _) = boundary_and_non_manifold_edges(&filled.faces);
    assert_eq!(boundary, n, "the figure-eight stays open");
}

#[test]
fn a_pinched_boundary_is_left_alone() {
    // Two triangles meeting only at vertex 0: one boundary chain through the pinch.
    let mesh = TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
        ],
        vec![[0, 1, 2], [0, 3, 4]],
    );
    let (same, stats) = fill_holes(&mesh, 10);
    assert_eq!(same, mesh);
    assert_eq!(stats.filled, 0);
    assert!(stats.skipped_non_manifold >= 1, "{stats:?}");
}

/// A square sheet (z = 0, normal +z) with a rhombus hole a, b, c, d, and a closed tetrahedron
/// standing on the hole's short diagonal a–c. The hole's planar triangulation needs the chord
/// a–c, which the tetrahedron already has (it would make a non-manifold edge); the sheet's outer
/// rim triangulates onto the sheet itself (coplanar faces folding onto each other).
#[test]
fn loops_whose_patch_would_be_non_manifold_or_cross_the_surface_stay_open() {
    let positions = vec![
        [-3.0, -3.0, 0.0], // 0 o1
        [3.0, -3.0, 0.0],  // 1 o2
        [3.0, 3.0, 0.0],   // 2 o3
        [-3.0, 3.0, 0.0],  // 3 o4
        [-1.0, 0.0, 0.0],  // 4 a
        [0.0, -2.0, 0.0],  // 5 b
        [1.0, 0.0, 0.0],   // 6 c
        [0.0, 2.0, 0.0],   // 7 d
        [0.0, 0.3, 1.0],   // 8 t
        [0.0, -0.3, 1.0],  // 9 u
    ];
    let sheet = [
        [0, 1, 5],
        [1, 6, 5],
        [1, 2, 6],
        [2, 7, 6],
        [2, 3, 7],
        [3, 4, 7],
        [3, 0, 4],
        [0, 5, 4],
    ];
    let tetrahedron = [[4, 6, 8], [6, 4, 9], [6, 9, 8], [4, 8, 9]];
    let mesh = TriMesh::new(
        positions,
        sheet.iter().chain(&tetrahedron).copied().collect(),
    );
    assert_eq!(boundary_and_non_manifold_edges(&mesh.faces), (8, 0));
    let (out, stats) = fill_holes(&mesh, 8);
    assert_eq!(out, mesh, "{stats:?}");
    assert_eq!(stats.loops, 2, "{stats:?}");
    assert_eq!(stats.filled, 0, "{stats:?}");
    assert_eq!(stats.skipped_existing_edge, 1, "{stats:?}");
    assert_eq!(stats.skipped_self_intersecting, 1, "{stats:?}");
    // Without the tetrahedron the hole closes; the rim still may not.
    let sheet_only = TriMesh::new(mesh.positions.clone(), sheet.to_vec());
    let (closed, stats) = fill_holes(&sheet_only, 8);
    assert_eq!(
        (stats.filled, stats.skipped_self_intersecting),
        (1, 1),
        "{stats:?}"
    );
    assert_eq!(closed.faces.len(), sheet.len() + 2);
    assert_eq!(boundary_and_non_manifold_edges(&closed.faces), (4, 0));
}
