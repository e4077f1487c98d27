//! Self-intersections of a triangle mesh: pairs of faces that meet where the mesh's connectivity
//! says they should not. Candidate pairs come from `parry3d`'s BVH (overlapping triangle AABBs,
//! one self-traversal); each pair is decided exactly with `robust::orient3d`/`orient2d` signs.
//!
//! Faces that share vertices are adjacent and always touch there; they count only where they
//! meet beyond what they share:
//! - sharing an edge: they intersect iff they are coplanar and fold onto each other (the two
//!   opposite vertices on the same side of the shared edge); otherwise their planes meet in the
//!   edge's line and each face meets that line only in the edge;
//! - sharing one vertex v: they intersect iff the edge of one opposite v meets the other face.
//!   (Their intersection is convex and contains v; if it holds another point, the segment from v
//!   along it ends first on the opposite edge of one of the two faces, inside the other.)
//! - sharing three vertices (a duplicated face): always counted.
//!
//! Faces with an index out of range, a non-finite vertex or exactly zero area are left out
//! (the quality report counts those under their own headings).

use parry3d_f64::partitioning::BvhWorkspace;
use rayon::prelude::*;
use robust::{orient2d, orient3d, Coord, Coord3D};
use serde::{Deserialize, Serialize};

use super::spatial::SurfaceIndex;
use super::trimesh::{cross, sub, TriMesh};

/// How many intersecting pairs [`SelfIntersections::first_pairs`] lists.
const LISTED_PAIRS: usize = 10;

/// Self-intersections of a mesh, as in the quality report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SelfIntersections {
    /// Unordered pairs of faces that intersect beyond the vertices they share.
    pub pairs: usize,
    /// Distinct faces in those pairs.
    pub faces: usize,
    /// The first pairs (face indices, smaller first, in ascending order).
    pub first_pairs: Vec<[u32; 2]>,
    /// Pairs with overlapping bounding boxes that were tested exactly.
    pub candidate_pairs: usize,
}

/// The self-intersections of `mesh` (see the module documentation for adjacent faces).
pub fn self_intersections(mesh: &TriMesh) -> SelfIntersections {
    let (hits, candidate_pairs) = intersecting_pairs(mesh);
    let mut faces: Vec<u32> = hits.iter().flatten().copied().collect();
    faces.sort_unstable();
    faces.dedup();
    SelfIntersections {
        pairs: hits.len(),
        faces: faces.len(),
        first_pairs: hits.iter().take(LISTED_PAIRS).copied().collect(),
        candidate_pairs,
    }
}

/// Every self-intersecting face pair of `mesh` (smaller index first, ascending), and how many
/// candidate pairs were tested exactly.
pub fn intersecting_pairs(mesh: &TriMesh) -> (Vec<[u32; 2]>, usize) {
    let Some(index) = SurfaceIndex::new(mesh) else {
        return (Vec::new(), 0);
    };
    let mut candidates: Vec<[u32; 2]> = Vec::new();
    let mut workspace = BvhWorkspace::default();
    index
        .parry_mesh()
        .bvh()
        .traverse_bvtt_single_tree::<false>(&mut workspace, &mut |a, b| {
            let (fa, fb) = (index.source_face(a), index.source_face(b));
            candidates.push([fa.min(fb), fa.max(fb)]);
        });
    let mut hits: Vec<[u32; 2]> = candidates
        .par_iter()
        .filter(|&&[a, b]| faces_intersect(mesh, a, b))
        .copied()
        .collect();
    hits.sort_unstable();
    hits.dedup();
    (hits, candidates.len())
}

/// Whether faces `a` and `b` of `mesh` (valid, non-zero area) intersect beyond their shared
/// vertices.
pub fn faces_intersect(mesh: &TriMesh, a: u32, b: u32) -> bool {
    let (fa, fb) = (mesh.faces[a as usize], mesh.faces[b as usize]);
    let p = fa.map(|v| mesh.positions[v as usize]);
    let q = fb.map(|v| mesh.positions[v as usize]);
    let shared: Vec<(usize, usize)> = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .filter(|&(i, j)| fa[i] == fb[j])
        .collect();
    match shared[..] {
        [] => triangles_intersect(p, q),
        [(i, j)] => {
            let (p1, p2) = (p[(i + 1) % 3], p[(i + 2) % 3]);
            let (q1, q2) = (q[(j + 1) % 3], q[(j + 2) % 3]);
            segment_meets_triangle(p1, p2, q) || segment_meets_triangle(q1, q2, p)
        }
        [(i0, _), (i1, _)] => {
            // The vertex of each face not on the shared edge.
            let wp = p[3 - i0 - i1];
            let wq = q[(0..3)
                .find(|&j| !shared.iter().any(|&(_, sj)| sj == j))
                .unwrap_or(0)];
            let (e0, e1) = (p[i0], p[i1]);
            if orient3d(c3(e0), c3(e1), c3(wp), c3(wq)) != 0.0 {
                return false;
            }
            let axis = drop_axis(p);
            let side = |w| orient2d(c2(e0, axis), c2(e1, axis), c2(w, axis)).signum();
            side(wp) == side(wq)
        }
        _ => true,
    }
}

/// Exact intersection test of two closed, non-degenerate triangles.
pub fn triangles_intersect(p: [[f64; 3]; 3], q: [[f64; 3]; 3]) -> bool {
    let side = |t: [[f64; 3]; 3], x: [f64; 3]| orient3d(c3(t[0]), c3(t[1]), c3(t[2]), c3(x));
    let sq = q.map(|x| side(p, x));
    if separated(sq) || separated(p.map(|x| side(q, x))) {
        return false;
    }
    if sq.iter().all(|&s| s == 0.0) {
        return coplanar_triangles_intersect(p, q);
    }
    // Not coplanar: the intersection is a segment on the planes' common line whose ends lie on
    // edges, so it is non-empty iff some edge of one meets the other.
    (0..3).any(|k| segment_meets_triangle(p[k], p[(k + 1) % 3], q))
        || (0..3).any(|k| segment_meets_triangle(q[k], q[(k + 1) % 3], p))
}

/// All three signs strictly positive or all strictly negative.
fn separated(s: [f64; 3]) -> bool {
    s.iter().all(|&x| x > 0.0) || s.iter().all(|&x| x < 0.0)
}

/// Exact test of the closed segment [a, b] against the closed triangle t (non-degenerate).
pub fn segment_meets_triangle(a: [f64; 3], b: [f64; 3], t: [[f64; 3]; 3]) -> bool {
    let plane = |x: [f64; 3]| orient3d(c3(t[0]), c3(t[1]), c3(t[2]), c3(x));
    let (sa, sb) = (plane(a), plane(b));
    if (sa > 0.0 && sb > 0.0) || (sa < 0.0 && sb < 0.0) {
        return false;
    }
    if sa == 0.0 && sb == 0.0 {
        let axis = drop_axis(t);
        let t2 = t.map(|x| c2(x, axis));
        let (a2, b2) = (c2(a, axis), c2(b, axis));
        return point_in_triangle_2d(a2, t2)
            || point_in_triangle_2d(b2, t2)
            || (0..3).any(|k| segments_meet_2d(a2, b2, t2[k], t2[(k + 1) % 3]));
    }
    // The segment reaches the plane: it meets the triangle iff its line passes through the
    // closed triangle, i.e. the three edge orientations about the line have no opposite signs.
    let s = [0, 1, 2].map(|k| orient3d(c3(a), c3(b), c3(t[k]), c3(t[(k + 1) % 3])));
    !(s.iter().any(|&x| x > 0.0) && s.iter().any(|&x| x < 0.0))
}

fn coplanar_triangles_intersect(p: [[f64; 3]; 3], q: [[f64; 3]; 3]) -> bool {
    let axis = drop_axis(p);
    let (p2, q2) = (p.map(|x| c2(x, axis)), q.map(|x| c2(x, axis)));
    (0..3).any(|i| (0..3).any(|j| segments_meet_2d(p2[i], p2[(i + 1) % 3], q2[j], q2[(j + 1) % 3])))
        || point_in_triangle_2d(p2[0], q2)
        || point_in_triangle_2d(q2[0], p2)
}

/// The coordinate to drop so that the triangle's projection keeps its area: the largest
/// component of its normal (nonzero for a triangle with area).
fn drop_axis(t: [[f64; 3]; 3]) -> usize {
    let n = cross(sub(t[1], t[0]), sub(t[2], t[0])).map(f64::abs);
    if n[0] >= n[1] && n[0] >= n[2] {
        0
    } else if n[1] >= n[2] {
        1
    } else {
        2
    }
}

fn c3(p: [f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// The projection dropping coordinate `axis`, as a right-handed pair where it matters not:
/// both triangles of a test use the same projection, so only consistency counts.
fn c2(p: [f64; 3], axis: usize) -> Coord<f64> {
    let (u, v) = match axis {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    Coord { x: p[u], y: p[v] }
}

fn point_in_triangle_2d(x: Coord<f64>, t: [Coord<f64>; 3]) -> bool {
    let s = [0, 1, 2].map(|k| orient2d(t[k], t[(k + 1) % 3], x));
    !(s.iter().any(|&v| v > 0.0) && s.iter().any(|&v| v < 0.0))
}

/// Exact test of two closed 2D segments.
pub(crate) fn segments_meet_2d(a: Coord<f64>, b: Coord<f64>, c: Coord<f64>, d: Coord<f64>) -> bool {
    let (o1, o2) = (orient2d(a, b, c).signum(), orient2d(a, b, d).signum());
    let (o3, o4) = (orient2d(c, d, a).signum(), orient2d(c, d, b).signum());
    let zero = |o: f64| o == 0.0;
    if !zero(o1) && !zero(o2) && !zero(o3) && !zero(o4) {
        return o1 != o2 && o3 != o4;
    }
    let within = |p: Coord<f64>, q: Coord<f64>, x: Coord<f64>| {
        x.x >= p.x.min(q.x) && x.x <= p.x.max(q.x) && x.y >= p.y.min(q.y) && x.y <= p.y.max(q.y)
    };
    (zero(o1) && within(a, b, c))
        || (zero(o2) && within(a, b, d))
        || (zero(o3) && within(c, d, a))
        || (zero(o4) && within(c, d, b))
        || (o1 * o2 < 0.0 && o3 * o4 < 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::math::{Isometry, Point};
    use parry3d_f64::shape::Triangle;
    use rand::{Rng, SeedableRng};

    fn parry_triangle(t: [[f64; 3]; 3]) -> Triangle {
        let [a, b, c] = t.map(|p| Point::new(p[0], p[1], p[2]));
        Triangle::new(a, b, c)
    }

    #[test]
    fn exact_test_agrees_with_parry_gjk_on_random_pairs() {
        // Generic pairs: no touching contacts, where GJK's tolerance and exact signs could
        // differ; a disagreement must be a near-contact by parry's own distance.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..3000 {
            let mut t = || [0; 3].map(|_| [0; 3].map(|_| rng.gen_range(-1.0..1.0)));
            let (p, q) = (t(), t());
            let ours = triangles_intersect(p, q);
            let (tp, tq) = (parry_triangle(p), parry_triangle(q));
            let id = Isometry::identity();
            let parry = parry3d_f64::query::intersection_test(&id, &tp, &id, &tq).unwrap();
            if ours != parry {
                let d = parry3d_f64::query::distance(&id, &tp, &id, &tq).unwrap();
                assert!(
                    d < 1e-9,
                    "{p:?} {q:?}: ours {ours}, parry {parry}, distance {d}"
                );
            }
            if ours {
                hits += 1
            } else {
                misses += 1
            }
        }
        assert!(hits > 300 && misses > 300, "{hits} / {misses}");
    }

    #[test]
    fn touching_and_coplanar_cases() {
        let t = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        // Vertex of one on the face of the other.
        assert!(triangles_intersect(
            t,
            [[0.2, 0.2, 0.0], [0.2, 0.2, 1.0], [0.5, 0.3, 1.0]]
        ));
        // Just above.
        assert!(!triangles_intersect(
            t,
            [[0.2, 0.2, 1e-300], [0.2, 0.2, 1.0], [0.5, 0.3, 1.0]]
        ));
        // Coplanar: overlapping, contained, disjoint.
        assert!(triangles_intersect(
            t,
            [[0.5, 0.5, 0.0], [-1.0, 0.2, 0.0], [0.2, -1.0, 0.0]]
        ));
        assert!(triangles_intersect(
            t,
            [[0.1, 0.1, 0.0], [0.2, 0.1, 0.0], [0.1, 0.2, 0.0]]
        ));
        assert!(!triangles_intersect(
            t,
            [[1.0, 1.0, 0.0], [2.0, 1.0, 0.0], [1.0, 2.0, 0.0]]
        ));
    }

    #[test]
    fn adjacent_faces_count_only_beyond_what_they_share() {
        let positions = vec![
            [0.0, 0.0, 0.0],   // 0
            [1.0, 0.0, 0.0],   // 1
            [0.0, 1.0, 0.0],   // 2
            [0.0, -1.0, 0.0],  // 3: across the edge 0-1, flat (fine)
            [0.3, 0.3, 0.0],   // 4: folded onto face 0 across the edge 0-1
            [0.2, 0.2, -1.0],  // 5
            [0.2, 0.2, 1.0],   // 6: with 5, the edge opposite 0 pierces face 0
            [-1.0, -1.0, 0.5], // 7
        ];
        let mesh = TriMesh::new(
            positions,
            vec![
                [0, 1, 2],
                [1, 0, 3],
                [0, 1, 4],
                [0, 5, 6],
                [0, 7, 3],
                [2, 1, 0],
            ],
        );
        assert!(
            !faces_intersect(&mesh, 0, 1),
            "flat neighbours across an edge"
        );
        assert!(faces_intersect(&mesh, 0, 2), "folded onto each other");
        assert!(
            faces_intersect(&mesh, 0, 3),
            "pierced by the edge opposite the shared vertex"
        );
        assert!(
            !faces_intersect(&mesh, 0, 4),
            "one shared vertex, apart elsewhere"
        );
        assert!(faces_intersect(&mesh, 0, 5), "the same face twice");
    }
}
