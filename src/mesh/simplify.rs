//! The lean final mesh: meshoptimizer's edge-collapse simplifier (Garland–Heckbert quadric
//! error, through the `meshopt` crate) within a geometric error bound, then the repairs its
//! collapses need so that a closed mesh stays closed.
//!
//! Marching tetrahedra put a vertex on every crossed pivot edge, so flat parts of a surface come
//! out as many thin triangles: on spot-mini (fused SDF, 270k pivots) 12% of the faces were
//! needles or caps. Collapsing the edges whose removal moves the surface by less than the bound
//! takes most of them (SPEC §6's classes) and 70% of the faces, and leaves the Chamfer distance to
//! the true surface as it was (docs/benchmarks.md).
//!
//! What the collapses can leave, and what is done about it:
//! - folds (two faces on one vertex triple, edges of more than two faces) and faces pushed
//!   through another sheet (more self-intersecting pairs than the input had): the input's
//!   two-ring of their vertices is locked and the simplification run again;
//! - two faces on the same three vertices (a thin pocket collapsed flat): both are removed;
//! - edges with more than two faces (non-manifold): their faces are removed;
//! - the small holes those removals open (and any other boundary loop of at most
//!   [`SimplifyOptions::fill_holes`] edges): closed by [`crate::mesh::fill_holes`].

use std::collections::HashMap;

use serde::Serialize;

use super::self_intersect::intersecting_pairs;
use super::trimesh::edge_faces;
use super::TriMesh;

/// Options of [`simplify`].
#[derive(Clone, Debug, PartialEq)]
pub struct SimplifyOptions {
    /// The largest distance a collapse may move the surface, as a fraction of the extent of the
    /// mesh's largest piece (the most faces; floaters far off would otherwise set the scale and
    /// let the collapses erase the object). 0 turns simplification off.
    pub relative_error: f64,
    /// Boundary loops of at most this many edges are closed afterwards.
    pub fill_holes: usize,
}

impl Default for SimplifyOptions {
    fn default() -> Self {
        SimplifyOptions {
            relative_error: 1e-3,
            fill_holes: 16,
        }
    }
}

/// What [`simplify`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SimplifyStats {
    pub faces_before: usize,
    pub faces_after: usize,
    /// The error meshoptimizer reports, relative to the extent of the largest piece.
    pub relative_error: f64,
    /// Reruns with vertices locked, and how many were locked in the end.
    pub lock_rounds: usize,
    pub locked_vertices: usize,
    pub duplicate_faces_removed: usize,
    pub non_manifold_faces_removed: usize,
    pub holes_filled: usize,
}

/// Reruns with more vertices locked, at most (module docs).
const LOCK_ROUNDS: usize = 4;

fn sorted(mut face: [u32; 3]) -> [u32; 3] {
    face.sort_unstable();
    face
}

/// The vertices of faces that share their vertex triple with another face, or lie on an edge of
/// more than two faces.
fn folded_vertices(faces: &[[u32; 3]]) -> Vec<u32> {
    let mut count: HashMap<[u32; 3], usize> = HashMap::new();
    for f in faces {
        *count.entry(sorted(*f)).or_default() += 1;
    }
    let mut out: Vec<u32> = faces
        .iter()
        .filter(|f| count[&sorted(**f)] > 1)
        .flatten()
        .copied()
        .collect();
    for edge in edge_faces(faces) {
        if edge.faces.len() > 2 {
            out.extend(edge.edge);
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The largest side of the bounding box of the connected piece with the most faces.
fn main_piece_extent(mesh: &TriMesh) -> f64 {
    let piece = super::trimesh::vertex_components(mesh.positions.len(), &mesh.faces);
    let mut faces_of: HashMap<u32, usize> = HashMap::new();
    for f in &mesh.faces {
        *faces_of.entry(piece[f[0] as usize]).or_default() += 1;
    }
    let Some((&main, _)) = faces_of
        .iter()
        .max_by_key(|&(&p, &n)| (n, std::cmp::Reverse(p)))
    else {
        return 0.0;
    };
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (p, _) in mesh
        .positions
        .iter()
        .zip(&piece)
        .filter(|(_, &c)| c == main)
    {
        for k in 0..3 {
            (lo[k], hi[k]) = (lo[k].min(p[k]), hi[k].max(p[k]));
        }
    }
    (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max)
}

/// When `faces` (over `mesh`'s vertices) have more self-intersecting pairs than `before`, the
/// vertices of the faces in those pairs.
fn crossing_vertices(mesh: &TriMesh, faces: &[[u32; 3]], before: usize) -> Vec<u32> {
    let candidate = TriMesh::new(mesh.positions.clone(), faces.to_vec());
    let pairs = intersecting_pairs(&candidate).0;
    if pairs.len() <= before {
        return Vec::new();
    }
    pairs
        .iter()
        .flatten()
        .flat_map(|&f| faces[f as usize])
        .collect()
}

/// `mesh` simplified within `options.relative_error` of its extent and repaired (module docs);
/// colours and normals follow the kept vertices. Border vertices stay where they are.
pub fn simplify(mesh: &TriMesh, options: &SimplifyOptions) -> (TriMesh, SimplifyStats) {
    let mut stats = SimplifyStats {
        faces_before: mesh.faces.len(),
        faces_after: mesh.faces.len(),
        ..SimplifyStats::default()
    };
    if options.relative_error <= 0.0 || mesh.faces.is_empty() {
        return (mesh.clone(), stats);
    }
    let positions: Vec<f32> = mesh
        .positions
        .iter()
        .flat_map(|p| p.map(|c| c as f32))
        .collect();
    let indices: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
    let bytes: &[u8] = bytemuck::cast_slice(&positions);
    let Ok(adapter) = meshopt::VertexDataAdapter::new(bytes, 12, 0) else {
        return (mesh.clone(), stats);
    };
    // meshoptimizer's errors are relative to the extent of all the vertices.
    let (whole, main) = (
        f64::from(meshopt::simplify_scale(&adapter)),
        main_piece_extent(mesh),
    );
    let to_meshopt = if whole > 0.0 && main > 0.0 {
        main / whole
    } else {
        1.0
    };
    // Collapses that fold two sheets together leave faces on one vertex triple or edges of more
    // than two faces, and collapses near another sheet can push a face through it; the original
    // mesh's two-ring of the vertices they touch is locked and the simplification run again
    // from the start, so those parts stay as marching tets made them.
    let rings = super::trimesh::vertex_neighbors(mesh.positions.len(), &mesh.faces);
    let crossings_before = intersecting_pairs(mesh).0.len();
    let mut lock = vec![false; mesh.positions.len()];
    let mut faces = Vec::new();
    for round in 0..=LOCK_ROUNDS {
        let mut error = 0.0f32;
        let kept = meshopt::simplify_with_locks(
            &indices,
            &adapter,
            &lock,
            0,
            (options.relative_error * to_meshopt) as f32,
            meshopt::SimplifyOptions::LockBorder,
            Some(&mut error),
        );
        stats.relative_error = f64::from(error) / to_meshopt;
        faces = kept.chunks_exact(3).map(|f| [f[0], f[1], f[2]]).collect();
        let mut bad = folded_vertices(&faces);
        bad.extend(crossing_vertices(mesh, &faces, crossings_before));
        if bad.is_empty() || round == LOCK_ROUNDS {
            break;
        }
        stats.lock_rounds += 1;
        for v in bad {
            for &n in &rings[v as usize] {
                lock[n as usize] = true;
                rings[n as usize]
                    .iter()
                    .for_each(|&m| lock[m as usize] = true);
            }
            lock[v as usize] = true;
        }
    }
    stats.locked_vertices = lock.iter().filter(|&&l| l).count();

    let mut seen: HashMap<[u32; 3], usize> = HashMap::new();
    for f in &faces {
        *seen.entry(sorted(*f)).or_default() += 1;
    }
    let unique: Vec<[u32; 3]> = faces
        .iter()
        .filter(|f| seen[&sorted(**f)] == 1)
        .copied()
        .collect();
    stats.duplicate_faces_removed = faces.len() - unique.len();

    let mut on_non_manifold = vec![false; unique.len()];
    for edge in edge_faces(&unique) {
        if edge.faces.len() > 2 {
            edge.faces
                .iter()
                .for_each(|&f| on_non_manifold[f as usize] = true);
        }
    }
    let manifold: Vec<[u32; 3]> = unique
        .iter()
        .zip(&on_non_manifold)
        .filter(|(_, &bad)| !bad)
        .map(|(f, _)| *f)
        .collect();
    stats.non_manifold_faces_removed = unique.len() - manifold.len();

    let mut out = mesh.with_faces(&manifold);
    if options.fill_holes > 0 {
        let (filled, fill) = super::fill_holes(&out, options.fill_holes);
        (out, stats.holes_filled) = (filled, fill.filled);
    }
    stats.faces_after = out.faces.len();
    (out, stats)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::mesh::delaunay::{DelaunayBackend, Tetrahedralizer};
    use crate::mesh::trimesh::{boundary_and_non_manifold_edges, connected_components};
    use crate::mesh::{marching_tets, quality_report, MarchingTetsOptions, QualityOptions};
    use rand::{Rng, SeedableRng};

    /// The marching-tets mesh of a unit sphere's SDF over the Delaunay of jittered grid points:
    /// the thin triangles that marching tets makes.
    pub(crate) fn sphere_mesh() -> TriMesh {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut points = Vec::new();
        let steps = 22;
        for i in 0..steps {
            for j in 0..steps {
                for k in 0..steps {
                    let at = |n: usize, r: &mut rand_chacha::ChaCha8Rng| {
                        -1.5 + 3.0 * (n as f64 + 0.5 + r.gen_range(-0.3..0.3)) / steps as f64
                    };
                    points.push([at(i, &mut rng), at(j, &mut rng), at(k, &mut rng)]);
                }
            }
        }
        let tets = DelaunayBackend::default()
            .tetrahedralize(&points)
            .unwrap()
            .tets;
        let sdf: Vec<f64> = points
            .iter()
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0)
            .collect();
        marching_tets(&points, &sdf, &tets, &MarchingTetsOptions::default())
            .unwrap()
            .mesh
    }

    #[test]
    fn simplification_keeps_a_closed_sphere_closed_on_its_surface_with_fewer_thin_faces() {
        let mesh = sphere_mesh();
        assert_eq!(boundary_and_non_manifold_edges(&mesh.faces), (0, 0));
        let before = quality_report(&mesh, &QualityOptions::default());
        let (lean, stats) = simplify(&mesh, &SimplifyOptions::default());
        lean.validate().unwrap();
        let after = quality_report(&lean, &QualityOptions::default());
        // Closed, one piece, oriented as before (outward: positive volume).
        assert_eq!(
            boundary_and_non_manifold_edges(&lean.faces),
            (0, 0),
            "{stats:?}"
        );
        assert_eq!(connected_components(lean.positions.len(), &lean.faces), 1);
        assert!(lean.signed_volume() > 0.0);
        // Leaner, with fewer thin faces.
        assert!(
            stats.faces_after * 2 < stats.faces_before,
            "{stats:?} ({} faces before)",
            mesh.faces.len()
        );
        assert!(
            after.degenerate.fraction < 0.5 * before.degenerate.fraction,
            "degenerate {} -> {}",
            before.degenerate.fraction,
            after.degenerate.fraction
        );
        // On the same surface: every vertex kept is one of the input's (within the sphere's
        // marching-tets error of 1), and the volume moves by under 1%.
        for p in &lean.positions {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.0).abs() < 0.02, "a vertex at radius {r}");
        }
        let volume = |m: &TriMesh| m.signed_volume();
        let change = (volume(&lean) - volume(&mesh)).abs() / volume(&mesh);
        assert!(change < 0.01, "volume changed by {change}");
        // Off: the mesh as it was.
        let off = SimplifyOptions {
            relative_error: 0.0,
            ..SimplifyOptions::default()
        };
        assert_eq!(simplify(&mesh, &off).0, mesh);
    }
}
