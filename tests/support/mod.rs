//! Helpers shared by the synthetic-scene tests (`mod support;` in each test crate; a crate uses
//! only some of them, hence the `dead_code` allowance).
#![allow(dead_code)]

use glomesh::geometry::pose_from_rotation_centre;
use glomesh::ids::ImageId;
use glomesh::io::colmap_db::{TwoViewConfig, TwoViewGeometry};
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A standard normal sample (Box–Muller: rand 0.8 without rand_distr).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// `cam_from_world` of a camera at `centre` looking at `target` (camera y roughly along world +y).
pub fn look_at(centre: Vector3<f64>, target: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - centre).normalize();
    let x = Vector3::y().cross(&z).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
        x.transpose(),
        y.transpose(),
        z.transpose(),
    ]));
    pose_from_rotation_centre(
        UnitQuaternion::from_rotation_matrix(&rotation),
        &centre.into(),
    )
}

/// A verified pair with only its inlier matches (no F/E/H, no relative pose), as the synthetic
/// databases write them.
pub fn verified_pair(
    image_id1: ImageId,
    image_id2: ImageId,
    config: TwoViewConfig,
    inlier_matches: Vec<[u32; 2]>,
) -> TwoViewGeometry {
    TwoViewGeometry {
        image_id1,
        image_id2,
        config,
        inlier_matches,
        f: None,
        e: None,
        h: None,
        qvec: None,
        tvec: None,
    }
}

/// A unit icosphere: the icosahedron with each triangle split into 4 `levels` times, vertices
/// pushed onto the sphere; closed, outward counter-clockwise faces, 20·4^levels faces.
pub fn icosphere(levels: u32) -> glomesh::mesh::TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .to_vec();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(faces.len() * 4);
        for f in &faces {
            let m = [0, 1, 2].map(|k| {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let (p, q) = (positions[a as usize], positions[b as usize]);
                    positions.push([0, 1, 2].map(|i| 0.5 * (p[i] + q[i])));
                    positions.len() as u32 - 1
                })
            });
            next.extend([
                [f[0], m[0], m[2]],
                [f[1], m[1], m[0]],
                [f[2], m[2], m[1]],
                [m[0], m[1], m[2]],
            ]);
        }
        faces = next;
    }
    for p in &mut positions {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        *p = p.map(|c| c / l);
    }
    glomesh::mesh::TriMesh::new(positions, faces)
}
