//! Model statistics: the numbers `colmap model_analyzer` prints, plus reprojection errors
//! recomputed with [`crate::camera`].

use serde::{Deserialize, Serialize};

use super::SparseModel;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelStats {
    pub cameras: usize,
    pub registered_images: usize,
    pub points: usize,
    pub observations: usize,
    pub mean_track_length: f64,
    pub mean_observations_per_image: f64,
    /// Mean over points of each point's mean reprojection error over its track, recomputed by
    /// projecting with the cameras (pixels; the same averaging as COLMAP's stored errors).
    pub mean_reprojection_error_px: f64,
    /// Mean over all observations of the recomputed reprojection error (pixels).
    pub mean_observation_error_px: f64,
    /// Mean of COLMAP's stored per-point errors (those ≥ 0), what `model_analyzer` prints.
    pub mean_stored_error_px: f64,
    /// Observations whose point lies at or behind the camera (not counted in the means).
    pub observations_behind_camera: usize,
}

fn mean(sum: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Assumes a validated model (every track element names an existing observation).
pub(super) fn compute(model: &SparseModel) -> ModelStats {
    let (mut point_sum, mut points_with_error) = (0.0, 0usize);
    let (mut obs_sum, mut obs_n, mut behind) = (0.0, 0usize, 0usize);
    let (mut stored_sum, mut stored_n) = (0.0, 0usize);
    for point in model.points.values() {
        if point.error >= 0.0 {
            stored_sum += point.error;
            stored_n += 1;
        }
        let (mut track_sum, mut track_n) = (0.0, 0usize);
        for (image_id, idx) in &point.track {
            let Some(image) = model.images.get(image_id) else {
                continue;
            };
            let (Some(camera), Some(observed)) = (
                model.cameras.get(&image.camera_id),
                image.points2d.get(*idx as usize),
            ) else {
                continue;
            };
            let point_cam = image
                .cam_from_world
                .transform_point(&point.xyz.into())
                .coords;
            match camera.project(point_cam) {
                Some(projected) => {
                    let error = (projected - observed.xy).norm();
                    track_sum += error;
                    track_n += 1;
                }
                None => behind += 1,
            }
        }
        obs_sum += track_sum;
        obs_n += track_n;
        if track_n > 0 {
            point_sum += track_sum / track_n as f64;
            points_with_error += 1;
        }
    }
    ModelStats {
        cameras: model.cameras.len(),
        registered_images: model.images.len(),
        points: model.points.len(),
        observations: model.num_observations(),
        mean_track_length: model.mean_track_length(),
        mean_observations_per_image: model.mean_observations_per_image(),
        mean_reprojection_error_px: mean(point_sum, points_with_error),
        mean_observation_error_px: mean(obs_sum, obs_n),
        mean_stored_error_px: mean(stored_sum, stored_n),
        observations_behind_camera: behind,
    }
}
