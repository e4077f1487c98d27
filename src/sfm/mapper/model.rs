//! The mapper's reconstruction as a COLMAP sparse model.

use nalgebra::Vector3;

use crate::ids::Point3DId;
use crate::io::colmap_model::{Image, Point3D, SparseModel};
use crate::sfm::filtering::Reconstruction;
use crate::sfm::output::{unmatched_points2d, GREY};
use crate::sfm::view_graph::ViewGraphInput;

/// The sparse model of the registered images: every keypoint as a `Point2D`, points numbered from
/// 1 in track order, each point's error its mean reprojection error.
pub(super) fn to_model(input: &ViewGraphInput, reconstruction: &Reconstruction) -> SparseModel {
    let mut model = SparseModel::default();
    let mut points2d = unmatched_points2d(&reconstruction.keypoints);
    let mut next_id = 1u64;
    for point in reconstruction.points.iter().flatten() {
        let observations: Vec<_> = point
            .observations
            .iter()
            .filter(|(image, _)| reconstruction.registered[*image])
            .copied()
            .collect();
        if observations.len() < 2 {
            continue;
        }
        let id = Point3DId(next_id);
        next_id += 1;
        let error = observations
            .iter()
            .map(|&(image, k)| reconstruction.reprojection_error(image, k, &point.xyz))
            .sum::<f64>()
            / observations.len() as f64;
        let mut track = Vec::with_capacity(observations.len());
        for &(image, k) in &observations {
            if let Some(p) = points2d[image].get_mut(k as usize) {
                p.point3d_id = Some(id);
            }
            track.push((input.images[reconstruction.images[image]].id, k));
        }
        model.points.insert(
            id,
            Point3D {
                xyz: Vector3::from(point.xyz),
                rgb: GREY,
                error,
                track,
            },
        );
    }
    for (k, &i) in reconstruction.images.iter().enumerate() {
        if !reconstruction.registered[k] {
            continue;
        }
        let db_image = &input.images[i];
        let camera = &reconstruction.cameras[reconstruction.image_camera[k]];
        model.cameras.insert(camera.id, camera.clone());
        model.images.insert(
            db_image.id,
            Image {
                id: db_image.id,
                camera_id: db_image.camera_id,
                name: db_image.name.clone(),
                cam_from_world: reconstruction.cams_from_world[k],
                points2d: std::mem::take(&mut points2d[k]),
            },
        );
    }
    model
}
