//! Ground-truth poses by image name, from a COLMAP model directory or a NeRF `transforms*.json`
//! (what `--gt` takes in `train` and `compare-colmap`).

use std::path::Path;

use nalgebra::Isometry3;

use super::colmap_model::{read_model, ModelError};
use super::nerf_transforms::{read_nerf_transforms, NerfError};

#[derive(Debug, thiserror::Error)]
pub enum GroundTruthError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    NerfTransforms(#[from] NerfError),
}

/// `(image name, cam_from_world)` of every image in `path`: a `.json` file is read as NeRF
/// transforms, anything else as a COLMAP model directory.
pub fn read_ground_truth(path: &Path) -> Result<Vec<(String, Isometry3<f64>)>, GroundTruthError> {
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    Ok(if is_json {
        read_nerf_transforms(path)?
    } else {
        read_model(path)?.named_poses()
    })
}
