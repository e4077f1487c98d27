//! Spatial queries on a triangle mesh through `parry3d` (f64 build): closest points, distances
//! and ray casts on its BVH; and the brute-force f64 closest point on a triangle that checks them.

use parry3d_f64::math::{Isometry, Point, Vector};
use parry3d_f64::query::{PointQuery, Ray, RayCast};
use parry3d_f64::shape::TriMesh as ParryMesh;

use super::trimesh::{cross, dot, norm, sub, TriMesh};

/// A mesh's faces in a `parry3d` BVH, with the map back to the mesh's face indices.
pub struct SurfaceIndex {
    mesh: ParryMesh,
    /// `face_ids[k]`: the index in the source mesh of parry's triangle k.
    face_ids: Vec<u32>,
}

impl SurfaceIndex {
    /// The faces of `mesh` that have an area: faces with an index out of range, a non-finite
    /// vertex or an exactly zero cross product are left out (a zero-area face adds no surface,
    /// and parry's projection onto it is not defined). `None` when no face is left.
    pub fn new(mesh: &TriMesh) -> Option<Self> {
        let nv = mesh.positions.len();
        let mut face_ids = Vec::with_capacity(mesh.faces.len());
        let mut indices = Vec::with_capacity(mesh.faces.len());
        for (f, face) in mesh.faces.iter().enumerate() {
            if face.iter().any(|&v| v as usize >= nv) {
                continue;
            }
            let p = face.map(|v| mesh.positions[v as usize]);
            if p.iter().flatten().any(|c| !c.is_finite()) {
                continue;
            }
            if cross(sub(p[1], p[0]), sub(p[2], p[0])) == [0.0; 3] {
                continue;
            }
            face_ids.push(f as u32);
            indices.push(*face);
        }
        let vertices = mesh
            .positions
            .iter()
            .map(|p| {
                // Non-finite vertices are used by no kept face; parry still builds the vertex
                // buffer's AABBs from faces only, but keep the buffer finite all the same.
                if p.iter().all(|c| c.is_finite()) {
                    Point::new(p[0], p[1], p[2])
                } else {
                    Point::origin()
                }
            })
            .collect();
        let mesh = ParryMesh::new(vertices, indices).ok()?;
        Some(Self { mesh, face_ids })
    }

    /// Number of faces in the index.
    pub fn face_count(&self) -> usize {
        self.face_ids.len()
    }

    /// The source-mesh index of parry's triangle `k`.
    pub fn source_face(&self, k: u32) -> u32 {
        self.face_ids[k as usize]
    }

    /// The parry mesh (for BVH traversals).
    pub fn parry_mesh(&self) -> &ParryMesh {
        &self.mesh
    }

    /// The point of the surface closest to `p`.
    pub fn closest_point(&self, p: [f64; 3]) -> [f64; 3] {
        let proj = self
            .mesh
            .project_local_point(&Point::new(p[0], p[1], p[2]), false);
        [proj.point.x, proj.point.y, proj.point.z]
    }

    /// Euclidean distance from `p` to the surface.
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        norm(sub(p, self.closest_point(p)))
    }

    /// Ray parameter `t` of the first hit of `origin + t·direction`, `0 < t ≤ max_t` (in units
    /// of `direction`'s length), either side of a face.
    pub fn cast_ray(&self, origin: [f64; 3], direction: [f64; 3], max_t: f64) -> Option<f64> {
        let ray = Ray::new(
            Point::new(origin[0], origin[1], origin[2]),
            Vector::new(direction[0], direction[1], direction[2]),
        );
        self.mesh
            .cast_ray(&Isometry::identity(), &ray, max_t, false)
    }
}

/// Closest point to `p` on the triangle (a, b, c), in plain f64 by Voronoi regions (Ericson,
/// Real-Time Collision Detection §5.1.5); the reference for [`SurfaceIndex::closest_point`].
/// A degenerate triangle falls through to its edges.
pub fn closest_point_on_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let n = cross(sub(b, a), sub(c, a));
    if n == [0.0; 3] {
        return closest_on_edges(p, a, b, c);
    }
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return lerp(a, ab, d1 / (d1 - d3));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return lerp(a, ac, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return lerp(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [
        a[0] + ab[0] * v + ac[0] * w,
        a[1] + ab[1] * v + ac[1] * w,
        a[2] + ab[2] * v + ac[2] * w,
    ]
}

/// Distance from `p` to `mesh` by visiting every face with [`closest_point_on_triangle`]
/// (∞ without faces); the brute-force reference of [`SurfaceIndex::distance`].
pub fn distance_brute_force(mesh: &TriMesh, p: [f64; 3]) -> f64 {
    mesh.faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
            norm(sub(p, closest_point_on_triangle(p, a, b, c)))
        })
        .fold(f64::INFINITY, f64::min)
}

fn lerp(a: [f64; 3], d: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + d[0] * t, a[1] + d[1] * t, a[2] + d[2] * t]
}

fn closest_on_segment(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let d = sub(b, a);
    let l2 = dot(d, d);
    if l2 == 0.0 {
        return a;
    }
    lerp(a, d, (dot(sub(p, a), d) / l2).clamp(0.0, 1.0))
}

fn closest_on_edges(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    [(a, b), (b, c), (c, a)]
        .map(|(u, v)| closest_on_segment(p, u, v))
        .into_iter()
        .min_by(|x, y| norm(sub(p, *x)).total_cmp(&norm(sub(p, *y))))
        .unwrap_or(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn reference_matches_dense_barycentric_search() {
        // The closest point minimizes |p − x| over the triangle: no barycentric grid point is
        // closer, and the closest point lies in the triangle.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let mut r = || [0; 3].map(|_| rng.gen_range(-1.0..1.0));
            let (a, b, c, p) = (r(), r(), r(), r());
            let q = closest_point_on_triangle(p, a, b, c);
            let dq = norm(sub(p, q));
            let n = 60;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    let x = [0, 1, 2].map(|k| a[k] + u * (b[k] - a[k]) + v * (c[k] - a[k]));
                    assert!(norm(sub(p, x)) >= dq - 1e-12);
                }
            }
        }
    }

    #[test]
    fn parry_closest_point_matches_reference() {
        let mesh = TriMesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.3, 0.3, 1.0],
            ],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
        );
        let index = SurfaceIndex::new(&mesh).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..500 {
            let p = [0; 3].map(|_| rng.gen_range(-1.5..2.0));
            let d = index.distance(p);
            let reference = distance_brute_force(&mesh, p);
            assert!((d - reference).abs() < 1e-12, "{p:?}: {d} vs {reference}");
        }
    }

    #[test]
    fn zero_area_faces_are_left_out_and_an_all_degenerate_mesh_has_no_index() {
        let flat = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2], [0, 1, 3]],
        );
        let index = SurfaceIndex::new(&flat).unwrap();
        assert_eq!(index.face_count(), 1);
        assert_eq!(index.source_face(0), 1);
        let collinear = TriMesh::new(flat.positions.clone(), vec![[0, 1, 2]]);
        assert!(SurfaceIndex::new(&collinear).is_none());
    }
}
