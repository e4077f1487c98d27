//! Camera poses are `nalgebra::Isometry3<f64>` named by their frames: `cam_from_world` maps world
//! points into the camera (`x_cam = R·x_world + t`, SPEC §0). These helpers convert to and from
//! COLMAP's `qvec` (w, x, y, z) and `tvec`.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// From COLMAP's qvec (w, x, y, z) and tvec, without renormalizing the quaternion, so that files
/// round-trip bit for bit.
pub fn pose_from_qvec_tvec(qvec: [f64; 4], tvec: [f64; 3]) -> Isometry3<f64> {
    let rotation =
        UnitQuaternion::new_unchecked(Quaternion::new(qvec[0], qvec[1], qvec[2], qvec[3]));
    Isometry3::from_parts(Translation3::from(Vector3::from(tvec)), rotation)
}

/// COLMAP's qvec (w, x, y, z).
pub fn qvec(pose: &Isometry3<f64>) -> [f64; 4] {
    let q = pose.rotation.quaternion();
    [q.w, q.i, q.j, q.k]
}

/// The camera centre in world coordinates, `c = −Rᵀt`.
pub fn centre(cam_from_world: &Isometry3<f64>) -> Point3<f64> {
    cam_from_world.inverse_transform_point(&Point3::origin())
}

/// Root-mean-square distance of `points` from their mean (0 for none).
pub fn rms_spread(points: &[Point3<f64>]) -> f64 {
    let n = points.len().max(1) as f64;
    let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    (points
        .iter()
        .map(|p| (p.coords - mean).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt()
}

/// The largest distance of a camera centre from the centres' mean (0 for none): the radius
/// 3DGS's scene extent and the mesh's TSDF truncation are scaled by.
pub fn camera_radius(cam_from_world: &[Isometry3<f64>]) -> f64 {
    // The centre as the inverse's translation: the trainer's learning rates depend on these
    // bits (tests/train_bit_identity.rs).
    let centres: Vec<Vector3<f64>> = cam_from_world
        .iter()
        .map(|p| p.inverse().translation.vector)
        .collect();
    let mean = centres.iter().sum::<Vector3<f64>>() / centres.len().max(1) as f64;
    centres
        .iter()
        .map(|c| (c - mean).norm())
        .fold(0.0, f64::max)
}

/// The pose with rotation `cam_from_world_rotation` whose centre is `centre_world`.
pub fn pose_from_rotation_centre(
    cam_from_world_rotation: UnitQuaternion<f64>,
    centre_world: &Point3<f64>,
) -> Isometry3<f64> {
    let translation = -(cam_from_world_rotation * centre_world.coords);
    Isometry3::from_parts(Translation3::from(translation), cam_from_world_rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qvec_round_trips_and_centre_maps_to_the_origin() {
        let q = [0.5, -0.5, 0.5, 0.5];
        let pose = pose_from_qvec_tvec(q, [1.0, 2.0, 3.0]);
        assert_eq!(qvec(&pose), q);
        assert!((pose * centre(&pose)).coords.norm() < 1e-15);
        let rebuilt = pose_from_rotation_centre(pose.rotation, &centre(&pose));
        assert!((rebuilt.translation.vector - pose.translation.vector).norm() < 1e-14);
    }
}
