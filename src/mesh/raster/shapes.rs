//! Small procedural meshes for the rasterizer's tests and benchmarks: an axis-aligned cube and a
//! jittered UV sphere with any number of triangles. Faces are counter-clockwise seen from
//! outside (outward normals), as [`crate::mesh::TriMesh`] expects.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An axis-aligned cube of half side `half` around `centre`: 8 vertices, 12 triangles.
pub fn cube(centre: [f64; 3], half: f64) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let positions = (0..8)
        .map(|k| {
            let s = |bit: usize| if k & bit != 0 { half } else { -half };
            [centre[0] + s(1), centre[1] + s(2), centre[2] + s(4)]
        })
        .collect();
    // Quads by outward axis; corners counter-clockwise seen from outside.
    let quads: [[u32; 4]; 6] = [
        [0, 4, 6, 2], // −x
        [1, 3, 7, 5], // +x
        [0, 1, 5, 4], // −y
        [2, 6, 7, 3], // +y
        [0, 2, 3, 1], // −z
        [4, 5, 7, 6], // +z
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (positions, faces)
}

/// A UV sphere of `rings` latitude bands and `segments` longitudes around `centre`, every vertex's
/// radius scaled by a factor in `[1 − jitter, 1 + jitter]` (seeded): `2·segments·(rings − 1)`
/// triangles. Needs `rings ≥ 2`, `segments ≥ 3`; smaller values are raised to those.
pub fn jittered_sphere(
    centre: [f64; 3],
    radius: f64,
    rings: usize,
    segments: usize,
    jitter: f64,
    seed: u64,
) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let (rings, segments) = (rings.max(2), segments.max(3));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut point = |theta: f64, phi: f64| {
        let r = radius * (1.0 + jitter * rng.gen_range(-1.0..=1.0));
        [
            centre[0] + r * theta.sin() * phi.cos(),
            centre[1] - r * theta.cos(),
            centre[2] + r * theta.sin() * phi.sin(),
        ]
    };
    let mut positions = vec![point(0.0, 0.0)];
    for ring in 1..rings {
        let theta = std::f64::consts::PI * ring as f64 / rings as f64;
        for s in 0..segments {
            positions.push(point(
                theta,
                std::f64::consts::TAU * s as f64 / segments as f64,
            ));
        }
    }
    positions.push(point(std::f64::consts::PI, 0.0));
    let last = (positions.len() - 1) as u32;
    let at = |ring: usize, s: usize| (1 + (ring - 1) * segments + s % segments) as u32;
    let mut faces = Vec::with_capacity(2 * segments * (rings - 1));
    for s in 0..segments {
        faces.push([0, at(1, s), at(1, s + 1)]);
        faces.push([last, at(rings - 1, s + 1), at(rings - 1, s)]);
    }
    for ring in 1..rings - 1 {
        for s in 0..segments {
            let (a, b, c, d) = (
                at(ring, s),
                at(ring, s + 1),
                at(ring + 1, s),
                at(ring + 1, s + 1),
            );
            faces.push([a, c, d]);
            faces.push([a, d, b]);
        }
    }
    (positions, faces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;

    #[test]
    fn shapes_are_closed_with_outward_normals() {
        let (p, f) = cube([1.0, 2.0, 3.0], 0.5);
        let cube = TriMesh::new(p, f);
        assert!(crate::mesh::trimesh::is_closed_and_oriented(&cube.faces));
        assert!((cube.signed_volume() - 1.0).abs() < 1e-12);
        let (p, f) = jittered_sphere([0.0; 3], 2.0, 12, 20, 0.0, 1);
        assert_eq!(f.len(), 2 * 20 * 11);
        let sphere = TriMesh::new(p, f);
        assert!(crate::mesh::trimesh::is_closed_and_oriented(&sphere.faces));
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 8.0;
        let v = sphere.signed_volume();
        assert!(v > 0.9 * ball && v < ball, "volume {v} vs {ball}");
    }
}
