//! Closing small holes: boundary loops of up to `max_edges` edges, each projected to its
//! best-fit plane and triangulated by `spade`'s 2D constrained Delaunay triangulation with the
//! loop as constraint edges; only the triangles inside the loop are kept, oriented so that every
//! loop edge is walked opposite to the face it borders (consistent with the neighbours).

use std::collections::HashMap;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use robust::{orient2d, Coord};
use serde::{Deserialize, Serialize};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

use super::self_intersect::{intersecting_pairs, segments_meet_2d};
use super::trimesh::{edge_faces, unique_edges, TriMesh};

/// What [`fill_holes`] did with each boundary loop.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FillStats {
    /// Boundary loops found (closed chains of boundary edges).
    pub loops: usize,
    /// Loops closed.
    pub filled: usize,
    /// Triangles added.
    pub faces_added: usize,
    /// Loops left open because they have more than `max_edges` edges.
    pub skipped_too_long: usize,
    /// Loops left open because their projection onto the best-fit plane overlaps itself (or
    /// repeats a point), so no planar triangulation of it exists.
    pub skipped_self_overlapping: usize,
    /// Boundary chains left open because they pass a vertex with several boundary edges leaving
    /// it (a pinch), or do not close.
    pub skipped_non_manifold: usize,
    /// Loops left open because their triangulation would add an edge the mesh already has
    /// (a chord between two loop vertices joined elsewhere: a non-manifold edge).
    #[serde(default)]
    pub skipped_existing_edge: usize,
    /// Loops left open because their patch would cross the rest of the surface.
    #[serde(default)]
    pub skipped_self_intersecting: usize,
}

/// `mesh` with every boundary loop of at most `max_edges` edges closed, and what was done. Faces
/// with an index out of range are ignored when finding loops; no vertex is added.
pub fn fill_holes(mesh: &TriMesh, max_edges: usize) -> (TriMesh, FillStats) {
    let mut stats = FillStats::default();
    let mut edges: std::collections::HashSet<[u32; 2]> =
        unique_edges(&mesh.faces).into_iter().collect();
    // Each filled loop's triangles, in order.
    let mut patches: Vec<Vec<[u32; 3]>> = Vec::new();
    for chain in boundary_chains(mesh) {
        stats.loops += 1;
        let Chain::Closed(lp) = chain else {
            stats.skipped_non_manifold += 1;
            continue;
        };
        if lp.len() > max_edges {
            stats.skipped_too_long += 1;
            continue;
        }
        let Some(tris) = triangulate_loop(&mesh.positions, &lp) else {
            stats.skipped_self_overlapping += 1;
            continue;
        };
        let n = lp.len();
        let on_loop = |a: u32, b: u32| {
            (0..n).any(|i| {
                let (p, q) = (lp[i], lp[(i + 1) % n]);
                (p, q) == (a, b) || (q, p) == (a, b)
            })
        };
        let chords: Vec<[u32; 2]> = unique_edges(&tris)
            .into_iter()
            .filter(|&[a, b]| !on_loop(a, b))
            .collect();
        if chords.iter().any(|e| edges.contains(e)) {
            stats.skipped_existing_edge += 1;
            continue;
        }
        edges.extend(chords);
        patches.push(tris);
    }
    // A patch that crosses the surface (a hole in a fold, a loop that is not flat) stays open.
    let mut out = mesh.clone();
    let first_new = out.faces.len();
    let patch_of: Vec<usize> = patches
        .iter()
        .enumerate()
        .flat_map(|(k, p)| std::iter::repeat_n(k, p.len()))
        .collect();
    out.faces.extend(patches.iter().flatten());
    let mut crossing = vec![false; patches.len()];
    let pairs = if patches.is_empty() {
        Vec::new()
    } else {
        intersecting_pairs(&out).0
    };
    let patch = |f: u32| (f as usize).checked_sub(first_new).map(|i| patch_of[i]);
    // First the patches that cross the mesh; then of two that cross each other, the larger.
    for &[a, b] in &pairs {
        match (patch(a), patch(b)) {
            (Some(k), None) | (None, Some(k)) => crossing[k] = true,
            (Some(i), Some(j)) if i == j => crossing[i] = true,
            _ => {}
        }
    }
    for &[a, b] in &pairs {
        if let (Some(i), Some(j)) = (patch(a), patch(b)) {
            if !crossing[i] && !crossing[j] {
                let larger = if patches[i].len() >= patches[j].len() {
                    i
                } else {
                    j
                };
                crossing[larger] = true;
            }
        }
    }
    out.faces.truncate(first_new);
    for (patch, crosses) in patches.iter().zip(&crossing) {
        if *crosses {
            stats.skipped_self_intersecting += 1;
        } else {
            stats.filled += 1;
            stats.faces_added += patch.len();
            out.faces.extend(patch);
        }
    }
    (out, stats)
}

enum Chain {
    /// Vertices in the direction the bordering faces walk their boundary edges.
    Closed(Vec<u32>),
    Broken,
}

/// The chains of boundary edges, each edge directed as its one face walks it.
fn boundary_chains(mesh: &TriMesh) -> Vec<Chain> {
    let nv = mesh.positions.len();
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .filter(|f| f.iter().all(|&v| (v as usize) < nv))
        .copied()
        .collect();
    // Directed boundary half-edges a → b, in a deterministic order.
    let mut half: Vec<[u32; 2]> = Vec::new();
    for e in edge_faces(&faces).iter().filter(|e| e.faces.len() == 1) {
        let f = faces[e.faces[0] as usize];
        let k = (0..3)
            .find(|&k| f[k] == e.edge[0] && f[(k + 1) % 3] == e.edge[1])
            .map_or([e.edge[1], e.edge[0]], |_| e.edge);
        half.push(k);
    }
    let mut outgoing: HashMap<u32, Vec<usize>> = HashMap::new();
    for (i, h) in half.iter().enumerate() {
        outgoing.entry(h[0]).or_default().push(i);
    }
    let mut used = vec![false; half.len()];
    let mut chains = Vec::new();
    for start in 0..half.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let origin = half[start][0];
        let mut verts = vec![origin];
        let mut pinched = outgoing[&origin].len() != 1;
        let mut at = half[start][1];
        let closed = loop {
            if at == origin {
                break true;
            }
            let outs = outgoing.get(&at).map_or(&[][..], |v| &v[..]);
            pinched |= outs.len() != 1;
            let Some(&next) = outs.iter().find(|&&h| !used[h]) else {
                break false;
            };
            used[next] = true;
            verts.push(at);
            at = half[next][1];
        };
        chains.push(if closed && !pinched && verts.len() >= 3 {
            Chain::Closed(verts)
        } else {
            Chain::Broken
        });
    }
    chains
}

/// The triangles closing the loop `lp` (vertices as the bordering faces walk them), or `None`
/// when its projection onto the best-fit plane is not a simple polygon.
fn triangulate_loop(positions: &[[f64; 3]], lp: &[u32]) -> Option<Vec<[u32; 3]>> {
    let n = lp.len();
    let pts: Vec<Vector3<f64>> = lp
        .iter()
        .map(|&v| Vector3::from(positions[v as usize]))
        .collect();
    let uv = project_to_best_fit_plane(&pts)?;
    if !is_simple_polygon(&uv) {
        return None;
    }
    let vertices: Vec<Point2<f64>> = uv.iter().map(|c| Point2::new(c.x, c.y)).collect();
    let edges: Vec<[usize; 2]> = (0..n).map(|i| [i, (i + 1) % n]).collect();
    let mut conflict = false;
    let cdt =
        ConstrainedDelaunayTriangulation::<Point2<f64>>::try_bulk_load_cdt(vertices, edges, |_| {
            conflict = true
        })
        .ok()?;
    if conflict || cdt.num_vertices() != n || cdt.num_constraints() != n {
        return None;
    }
    let inside = faces_inside_constraints(&cdt);
    // The new faces walk the loop backwards; spade's triangles are counter-clockwise in (u, v),
    // so flip them when the backward loop is clockwise there.
    let flip = signed_area(&uv) > 0.0;
    let tris: Vec<[u32; 3]> = cdt
        .inner_faces()
        .filter(|f| inside[f.fix().index()])
        .map(|f| {
            let [a, b, c] = f.vertices().map(|v| lp[v.fix().index()]);
            if flip {
                [a, c, b]
            } else {
                [a, b, c]
            }
        })
        .collect();
    // A simple polygon of n vertices triangulates into n − 2 triangles, without Steiner points.
    (tris.len() == n - 2).then_some(tris)
}

/// Per face index of `cdt`: whether the face is enclosed by constraint edges, found by flooding
/// from the convex hull across edges that are not constraints.
fn faces_inside_constraints(cdt: &ConstrainedDelaunayTriangulation<Point2<f64>>) -> Vec<bool> {
    let mut inside = vec![true; cdt.num_all_faces()];
    inside[cdt.outer_face().fix().index()] = false;
    let mut stack: Vec<_> = cdt
        .inner_faces()
        .filter(|f| {
            f.adjacent_edges()
                .iter()
                .any(|e| e.rev().face().is_outer() && !e.is_constraint_edge())
        })
        .collect();
    for f in &stack {
        inside[f.fix().index()] = false;
    }
    while let Some(f) = stack.pop() {
        for e in f.adjacent_edges() {
            if e.is_constraint_edge() {
                continue;
            }
            if let Some(g) = e.rev().face().as_inner() {
                if inside[g.fix().index()] {
                    inside[g.fix().index()] = false;
                    stack.push(g);
                }
            }
        }
    }
    inside
}

/// The points in coordinates of their least-squares plane (through the centroid, normal along
/// the covariance's smallest eigenvector); `None` for non-finite input.
fn project_to_best_fit_plane(pts: &[Vector3<f64>]) -> Option<Vec<Coord<f64>>> {
    // The eigen solver iterates until convergence, which NaN never reaches.
    if pts.iter().any(|p| !p.iter().all(|c| c.is_finite())) {
        return None;
    }
    let centroid = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let cov = pts.iter().fold(Matrix3::zeros(), |m, p| {
        let d = p - centroid;
        m + d * d.transpose()
    });
    let eig = SymmetricEigen::new(cov);
    let k = eig.eigenvalues.imin();
    let normal = eig.eigenvectors.column(k).into_owned();
    // Any unit vector orthogonal to the normal, then the third axis completes a right-handed
    // frame (u, v, normal).
    let helper = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = normal.cross(&helper).try_normalize(0.0)?;
    let v = normal.cross(&u);
    let uv: Vec<Coord<f64>> = pts
        .iter()
        .map(|p| Coord {
            x: (p - centroid).dot(&u),
            y: (p - centroid).dot(&v),
        })
        .collect();
    uv.iter()
        .all(|c| c.x.is_finite() && c.y.is_finite())
        .then_some(uv)
}

/// Whether the closed polygon is simple: non-adjacent edges do not meet (exactly), adjacent ones
/// meet only at their shared vertex (no fold back along a line).
fn is_simple_polygon(p: &[Coord<f64>]) -> bool {
    let n = p.len();
    for i in 0..n {
        let (a, b, c) = (p[i], p[(i + 1) % n], p[(i + 2) % n]);
        let back = (a.x - b.x) * (c.x - b.x) + (a.y - b.y) * (c.y - b.y) > 0.0;
        if (a.x == b.x && a.y == b.y) || (orient2d(a, b, c) == 0.0 && back) {
            return false;
        }
        // The edge (a, b) against every edge not sharing a vertex with it.
        for j in i + 2..n {
            if (j + 1) % n == i {
                continue;
            }
            if segments_meet_2d(a, b, p[j], p[(j + 1) % n]) {
                return false;
            }
        }
    }
    true
}

/// Shoelace area, positive for a counter-clockwise polygon.
fn signed_area(p: &[Coord<f64>]) -> f64 {
    let n = p.len();
    0.5 * (0..n)
        .map(|i| p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y)
        .sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(x: f64, y: f64) -> Coord<f64> {
        Coord { x, y }
    }

    #[test]
    fn simple_polygons_and_overlaps() {
        let square = [c(0.0, 0.0), c(1.0, 0.0), c(1.0, 1.0), c(0.0, 1.0)];
        assert!(is_simple_polygon(&square));
        let bowtie = [c(0.0, 0.0), c(1.0, 1.0), c(1.0, 0.0), c(0.0, 1.0)];
        assert!(!is_simple_polygon(&bowtie));
        let repeated = [c(0.0, 0.0), c(1.0, 0.0), c(0.0, 0.0), c(0.0, 1.0)];
        assert!(!is_simple_polygon(&repeated));
        let fold = [c(0.0, 0.0), c(2.0, 0.0), c(1.0, 0.0), c(0.0, 1.0)];
        assert!(!is_simple_polygon(&fold));
        assert!((signed_area(&square) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn a_concave_loop_keeps_only_inside_triangles() {
        // An L-shaped hexagon in z = 0: its convex hull has one triangle outside the polygon.
        let positions = vec![
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 2.0, 0.0],
            [0.0, 2.0, 0.0],
        ];
        let lp: Vec<u32> = (0..6).collect();
        let tris = triangulate_loop(&positions, &lp).unwrap();
        assert_eq!(tris.len(), 4);
        let mesh = TriMesh::new(positions, tris);
        assert!((mesh.area() - 3.0).abs() < 1e-12);
        // The loop runs counter-clockwise seen from +z, so the patch must face −z.
        let n: f64 = (0..mesh.faces.len())
            .map(|f| mesh.face_normal_raw(f)[2])
            .sum();
        assert!(n < 0.0);
    }
}
