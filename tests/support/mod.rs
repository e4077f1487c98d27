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
