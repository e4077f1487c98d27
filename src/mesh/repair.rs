//! Needles and caps out of a final mesh (SPEC §6's almost-degenerate classes), by CGAL's
//! `PMP::experimental::remove_almost_degenerate_faces` through the bridge.
//!
//! Marching tetrahedra put a vertex wherever the zero level crosses a pivot edge, and a crossing
//! near an edge's end makes a sliver: on spot-mini (fused SDF, 270k pivots) 12% of the faces are
//! needles (longest/shortest edge ≥ 10) or caps (an angle ≥ 160°). CGAL collapses a needle's
//! shortest edge onto one of its ends and flips the edge opposite a cap's wide angle, each only
//! where the mesh stays manifold and no face turns over. No vertex moves and none is created,
//! so the surface moves by at most a needle's short edge or a cap's height, and every attribute
//! (colours, normals) follows its vertex. CGAL 5.5 crashes on a few meshes here; the call runs in
//! a child process ([`crate::bridge::isolated`]), and such a mesh comes back as it was.

use serde::Serialize;

use super::quality::QualityOptions;
use super::self_intersect::intersecting_pairs;
use super::trimesh::{split_pinched_vertices, vertex_neighbors};
use super::TriMesh;
use crate::bridge::cgal;

/// Reruns with the neighbourhoods of new self-intersections locked, at most.
const LOCK_ROUNDS: usize = 4;
/// How many rings around a self-intersecting face's vertices each round locks.
const LOCK_RINGS: usize = 2;

/// What [`remove_needles_and_caps`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RepairStats {
    pub faces_before: usize,
    pub faces_after: usize,
    pub vertices_removed: usize,
    /// False when CGAL stopped with bad faces it could neither collapse nor flip.
    pub converged: bool,
    /// Self-intersecting face pairs before and after.
    pub self_intersections_before: usize,
    pub self_intersections_after: usize,
    /// Reruns with vertices locked, and how many were locked in the end.
    pub lock_rounds: usize,
    pub locked_vertices: usize,
    /// Why the mesh came back as it was: an invalid mesh (an index out of range, a non-finite
    /// coordinate), non-manifold connectivity (CGAL's Surface_mesh refuses it), CGAL crashed, or
    /// every round added self-intersections.
    pub skipped: Option<String>,
}

/// `mesh` without its needles and caps, at the thresholds of `classes` (the quality report's:
/// ratio 10, angle 160°).
///
/// A collapse or flip that CGAL finds locally valid can still push a face through a nearby
/// sheet of the surface. So the result is checked for self-intersecting pairs, and while it has
/// more than the input, the run starts again from the input with the input vertices within
/// [`LOCK_RINGS`] rings of those faces locked (never removed, their edges never flipped), up to
/// [`LOCK_ROUNDS`] times. A mesh CGAL cannot take (non-manifold), or one that still gains
/// self-intersections, comes back as it was, with the reason in [`RepairStats::skipped`].
pub fn remove_needles_and_caps(mesh: &TriMesh, classes: &QualityOptions) -> (TriMesh, RepairStats) {
    let mut stats = RepairStats {
        faces_before: mesh.faces.len(),
        faces_after: mesh.faces.len(),
        ..Default::default()
    };
    if let Err(e) = mesh.validate() {
        stats.skipped = Some(e);
        return (mesh.clone(), stats);
    }
    let before = intersecting_pairs(mesh).0.len();
    (
        stats.self_intersections_before,
        stats.self_intersections_after,
    ) = (before, before);
    // Surface_mesh takes no pinched vertex: each fan gets its own copy, merged again after.
    let (split_faces, split_origin) = split_pinched_vertices(mesh.positions.len(), &mesh.faces);
    let split_positions: Vec<[f64; 3]> = split_origin
        .iter()
        .map(|&v| mesh.positions[v as usize])
        .collect();
    let neighbours = vertex_neighbors(mesh.positions.len(), &mesh.faces);
    let mut locked = vec![false; mesh.positions.len()];
    for round in 0..=LOCK_ROUNDS {
        let locked_split: Vec<u32> = (0..split_origin.len() as u32)
            .filter(|&v| locked[split_origin[v as usize] as usize])
            .collect();
        let repaired = match cgal::remove_almost_degenerate_faces(
            &split_positions,
            &split_faces,
            &locked_split,
            classes.needle_ratio,
            classes.cap_cos(),
        ) {
            Ok(r) => r,
            Err(e) => {
                stats.skipped = Some(e.to_string());
                return (mesh.clone(), stats);
            }
        };
        let origin: Vec<u32> = repaired
            .vertex_origin
            .iter()
            .map(|&v| split_origin[v as usize])
            .collect();
        let out = merged(mesh, &origin, &repaired.faces);
        let pairs = intersecting_pairs(&out.0).0;
        stats.lock_rounds = round;
        stats.locked_vertices = locked.iter().filter(|&&l| l).count();
        if pairs.len() <= before {
            let out = out.0;
            stats.faces_after = out.faces.len();
            stats.vertices_removed = mesh.positions.len() - out.positions.len();
            stats.converged = repaired.converged;
            stats.self_intersections_after = pairs.len();
            return (out, stats);
        }
        let mut ring: Vec<u32> = pairs
            .iter()
            .flatten()
            .flat_map(|&f| out.0.faces[f as usize])
            .map(|v| out.1[v as usize])
            .collect();
        for _ in 0..=LOCK_RINGS {
            let mut next = Vec::new();
            for &v in &ring {
                if !std::mem::replace(&mut locked[v as usize], true) {
                    next.extend(&neighbours[v as usize]);
                }
            }
            ring = next;
        }
    }
    stats.skipped = Some(format!(
        "every one of {} runs added self-intersecting face pairs",
        LOCK_ROUNDS + 1
    ));
    (mesh.clone(), stats)
}

/// The repaired faces over `mesh`'s vertices (`origin`: the input vertex of each repaired
/// vertex): copies of a split vertex merged again, faces that then repeat a vertex dropped.
/// With it, the input vertex of each output vertex.
fn merged(mesh: &TriMesh, origin: &[u32], faces: &[[u32; 3]]) -> (TriMesh, Vec<u32>) {
    let faces: Vec<[u32; 3]> = faces
        .iter()
        .map(|f| f.map(|v| origin[v as usize]))
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .collect();
    mesh.with_faces_and_origin(&faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::quality::quality_report;

    /// A unit square split along a diagonal whose one corner is pulled to within 1e-3 of the
    /// next: the two faces beside that short edge are needles, and the lifted centre vertex keeps
    /// the mesh from being flat.
    fn square_with_needles() -> TriMesh {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1e-3, 0.0],
            [0.5, 0.5, 0.2],
        ];
        // 0-1-4 is a needle beside edge 1-4; the fan around 5 closes the rest.
        let faces = vec![[0, 1, 4], [0, 4, 5], [4, 2, 5], [2, 3, 5], [3, 0, 5]];
        let colors = (0..positions.len()).map(|i| [i as f64, 0.0, 0.0]).collect();
        TriMesh {
            positions,
            faces,
            normals: None,
            colors: Some(colors),
        }
    }

    #[test]
    fn needles_go_and_colours_follow_their_vertices() {
        let mesh = square_with_needles();
        let options = QualityOptions {
            self_intersections: false,
            ..Default::default()
        };
        let before = quality_report(&mesh, &options);
        assert!(before.degenerate.needle >= 1, "{:?}", before.degenerate);
        let (out, stats) = remove_needles_and_caps(&mesh, &options);
        assert_eq!(stats.skipped, None);
        assert!(stats.converged);
        let after = quality_report(&out, &options);
        assert_eq!(
            after.degenerate.needle + after.degenerate.cap,
            0,
            "{after:?}"
        );
        assert_eq!(after.boundary_edges, before.boundary_edges - 1);
        assert!(out.faces.len() < mesh.faces.len());
        // Every kept vertex is an input vertex with its own colour.
        let colors = out.colors.as_ref().unwrap();
        for (p, c) in out.positions.iter().zip(colors) {
            assert_eq!(mesh.positions[c[0] as usize], *p);
        }
    }

    #[test]
    fn a_pinched_vertex_is_split_for_cgal_and_merged_again() {
        // Two needled squares touching at one corner: (1, 1, 0) is the first's vertex 2 and the
        // second's vertex 0.
        let one = square_with_needles();
        let n = one.positions.len() as u32;
        let mut mesh = one.clone();
        mesh.positions
            .extend(one.positions.iter().map(|p| [p[0] + 1.0, p[1] + 1.0, p[2]]));
        mesh.colors = None;
        mesh.faces.extend(
            one.faces
                .iter()
                .map(|f| f.map(|v| if v == 0 { 2 } else { v + n })),
        );
        let options = QualityOptions::default();
        let (out, stats) = remove_needles_and_caps(&mesh, &options);
        assert_eq!(stats.skipped, None);
        let after = quality_report(&out, &options);
        assert_eq!(
            after.degenerate.needle + after.degenerate.cap,
            0,
            "{after:?}"
        );
        // Still one vertex at the shared corner.
        let corner = out
            .positions
            .iter()
            .filter(|p| **p == [1.0, 1.0, 0.0])
            .count();
        assert_eq!(corner, 1);
    }

    #[test]
    fn a_marching_tets_sphere_loses_most_thin_faces_and_stays_closed_on_its_surface() {
        let mesh = crate::mesh::simplify::tests::sphere_mesh();
        let options = QualityOptions::default();
        let before = quality_report(&mesh, &options);
        let (out, stats) = remove_needles_and_caps(&mesh, &options);
        let after = quality_report(&out, &options);
        assert_eq!(stats.skipped, None);
        assert!(
            after.degenerate.fraction < 0.25 * before.degenerate.fraction,
            "{} -> {}",
            before.degenerate.fraction,
            after.degenerate.fraction
        );
        assert_eq!(
            (
                after.boundary_edges,
                after.non_manifold_edges,
                after.components
            ),
            (0, 0, 1)
        );
        assert!(
            after.self_intersections.unwrap().pairs <= before.self_intersections.unwrap().pairs
        );
        // Every vertex is an input vertex; the volume barely moves.
        let input: std::collections::HashSet<[u64; 3]> =
            mesh.positions.iter().map(|p| p.map(f64::to_bits)).collect();
        assert!(out
            .positions
            .iter()
            .all(|p| input.contains(&p.map(f64::to_bits))));
        let change = (out.signed_volume() - mesh.signed_volume()).abs() / mesh.signed_volume();
        assert!(change < 1e-3, "volume changed by {change}");
    }

    #[test]
    fn non_manifold_input_comes_back_unchanged_with_the_reason() {
        // Three faces on edge 0-1.
        let mesh = TriMesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            faces: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
            normals: None,
            colors: None,
        };
        let (out, stats) = remove_needles_and_caps(&mesh, &QualityOptions::default());
        assert_eq!(out, mesh);
        let why = stats.skipped.unwrap();
        assert!(why.contains("refused face"), "{why}");
    }
}
