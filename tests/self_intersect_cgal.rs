//! The self-intersecting face pairs of `mesh::self_intersect` against CGAL's
//! `PMP::self_intersections`, pair for pair: fandisk (none), spheres with vertices pushed through
//! the far side, two interpenetrating spheres, crossing quads, and a fold across an edge.

mod support;

use glomesh::bridge::cgal;
use glomesh::mesh::{read_mesh, self_intersections, TriMesh};

/// Every intersecting pair by our BVH + exact tests (all of them, not the first few).
fn ours(mesh: &TriMesh) -> Vec<[u32; 2]> {
    let n = self_intersections(mesh);
    let mut pairs: Vec<[u32; 2]> = Vec::new();
    let nf = mesh.faces.len() as u32;
    // The report lists only the first pairs; recompute them all for the comparison, and check
    // the count agrees with the report.
    for a in 0..nf {
        for b in a + 1..nf {
            if glomesh::mesh::self_intersect::faces_intersect(mesh, a, b) {
                pairs.push([a, b]);
            }
        }
    }
    assert_eq!(pairs.len(), n.pairs);
    pairs
}

fn assert_same_as_cgal(name: &str, mesh: &TriMesh) -> usize {
    let cgal = cgal::self_intersections(&mesh.positions, &mesh.faces).unwrap();
    let ours = ours(mesh);
    assert_eq!(ours, cgal, "{name}");
    ours.len()
}

#[test]
fn fandisk_has_none_in_both() {
    let m = read_mesh(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/meshes/fandisk.off"
    ))
    .unwrap();
    let cgal = cgal::self_intersections(&m.positions, &m.faces).unwrap();
    assert!(cgal.is_empty());
    assert_eq!(self_intersections(&m).pairs, 0);
}

#[test]
fn pushed_spheres_agree_pair_for_pair() {
    let mut total = 0;
    for (level, pushes) in [
        (1, vec![(0, -1.5)]),
        (2, vec![(0, -1.6), (40, 0.2), (7, 1.9)]),
    ] {
        let mut m = support::icosphere(level);
        for &(v, s) in &pushes {
            m.positions[v] = m.positions[v].map(|c| s * c);
        }
        total += assert_same_as_cgal(&format!("level {level} {pushes:?}"), &m);
    }
    assert!(total > 10, "{total}");
}

#[test]
fn interpenetrating_spheres_agree() {
    let a = support::icosphere(2);
    let mut m = a.clone();
    let offset = a.positions.len() as u32;
    m.positions.extend(
        a.positions
            .iter()
            .map(|p| [p[0] + 0.8, p[1] + 0.1, p[2] - 0.05]),
    );
    m.faces
        .extend(a.faces.iter().map(|f| f.map(|v| v + offset)));
    assert!(assert_same_as_cgal("two spheres", &m) > 20);
}

#[test]
fn crossing_quads_and_a_fold_agree() {
    let quads = TriMesh::new(
        vec![
            [-1.0, -1.0, 0.0],
            [1.0, -1.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
            [-0.25, 0.0, -1.0],
            [0.75, 0.0, -1.0],
            [0.75, 0.0, 1.0],
            [-0.25, 0.0, 1.0],
        ],
        vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
    );
    assert_eq!(assert_same_as_cgal("quads", &quads), 3);
    // Two faces across the edge 0-1, the second folded flat onto the first.
    let fold = TriMesh::new(
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.3, 0.3, 0.0],
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(assert_same_as_cgal("fold", &fold), 1);
}
