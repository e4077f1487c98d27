//! A training run directory as the mesh extraction reads it: `splats.ply`, the refined model
//! in `sparse/` (pinhole, full resolution) and `config.toml` (the training resolution and
//! background), so the depth is rendered from the poses and at the size the splats were
//! trained at.

use std::path::{Path, PathBuf};

use super::SurfaceView;
use crate::io::colmap_model::read_model;
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::Gaussians;
use crate::train::config::TrainConfig;
use crate::train::run::scaled_model;

/// What [`read_run_dir`] found.
pub struct TrainedRun {
    pub gaussians: Gaussians,
    pub views: Vec<SurfaceView>,
    pub render: RenderOptions,
    pub config: TrainConfig,
    /// The SDF logits of a mesh-phase run ([`super::pivot_sdf`]), when it wrote them.
    pub pivot_sdf: Option<Vec<f32>>,
}

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{}: not a training run directory (no {missing}); make one with `glomesh train`", dir.display())]
    NotARun { dir: PathBuf, missing: &'static str },
    #[error(transparent)]
    Config(#[from] crate::train::config::ConfigError),
    #[error(transparent)]
    Model(#[from] crate::io::colmap_model::ModelError),
    #[error(transparent)]
    Ply(#[from] crate::splat::ply::PlyError),
    #[error(transparent)]
    PivotSdf(#[from] super::pivot_sdf::PivotSdfError),
    #[error("{}: image {image}: camera {camera} is not a pinhole camera", dir.display())]
    NotPinhole {
        dir: PathBuf,
        image: String,
        camera: u32,
    },
}

/// Reads the run in `dir`.
pub fn read_run_dir(dir: &Path) -> Result<TrainedRun, RunDirError> {
    for missing in ["splats.ply", "sparse", "config.toml"] {
        if !dir.join(missing).exists() {
            return Err(RunDirError::NotARun {
                dir: dir.to_path_buf(),
                missing,
            });
        }
    }
    let config = TrainConfig::read(&dir.join("config.toml"))?;
    let gaussians = crate::splat::ply::read_ply(&dir.join("splats.ply"))?;
    let model = scaled_model(&read_model(dir.join("sparse"))?, config.views.downscale);
    let mut views = Vec::with_capacity(model.images.len());
    for image in model.images.values() {
        let camera = model
            .cameras
            .get(&image.camera_id)
            .and_then(Pinhole::from_camera)
            .ok_or_else(|| RunDirError::NotPinhole {
                dir: dir.to_path_buf(),
                image: image.name.clone(),
                camera: image.camera_id.0,
            })?;
        views.push(SurfaceView {
            name: image.name.clone(),
            cam_from_world: image.cam_from_world,
            camera,
        });
    }
    views.sort_by(|a, b| a.name.cmp(&b.name));
    let render = config.train.render.clone();
    let sdf_path = dir.join(super::pivot_sdf::FILE_NAME);
    let pivot_sdf = if sdf_path.exists() {
        Some(super::pivot_sdf::read(&sdf_path, gaussians.len())?)
    } else {
        None
    };
    Ok(TrainedRun {
        gaussians,
        views,
        render,
        config,
        pivot_sdf,
    })
}
