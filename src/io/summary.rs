//! What `glomesh colmap-info` reports about a database or a sparse model.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::colmap_db::{ColmapDatabase, DbCounts, DbError};
use super::colmap_model::{detect_format, read_model_as, ModelError, ModelFormat, ModelStats};
use super::images::{check_image_sizes, check_model_images, ImageError};

#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    #[error(transparent)]
    Database(#[from] DbError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("{}: no such file or directory", .0.display())]
    NotFound(PathBuf),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

#[derive(Clone, Debug, Serialize)]
pub struct DatabaseSummary {
    pub path: PathBuf,
    #[serde(flatten)]
    pub counts: DbCounts,
    pub mean_keypoints_per_image: f64,
    /// Images found in `--images` with their cameras' sizes, if a directory was given.
    pub images_checked: Option<usize>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ModelSummary {
    pub path: PathBuf,
    pub format: ModelFormat,
    #[serde(flatten)]
    pub stats: ModelStats,
    pub images_checked: Option<usize>,
}

#[derive(Clone, Debug, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Summary {
    Database(DatabaseSummary),
    Model(ModelSummary),
}

/// Summarizes `path`: a directory is read as a sparse model, a file as a COLMAP database.
/// With `images_dir`, also checks that every image exists there with its camera's size.
pub fn summarize(path: &Path, images_dir: Option<&Path>) -> Result<Summary, SummaryError> {
    if path.is_dir() {
        let format = detect_format(path)?;
        let model = read_model_as(path, format)?;
        let images_checked = images_dir
            .map(|dir| check_model_images(&model, dir))
            .transpose()?;
        Ok(Summary::Model(ModelSummary {
            path: path.to_path_buf(),
            format,
            stats: model.stats(),
            images_checked,
        }))
    } else if path.is_file() {
        let db = ColmapDatabase::open(path)?;
        let counts = db.counts()?;
        // Decoding cameras and images checks them (model ids, parameter counts) even without
        // --images; they are small.
        let cameras = db.cameras()?;
        let images = db.images()?;
        let images_checked = match images_dir {
            Some(dir) => {
                let mut pairs = Vec::new();
                for image in images.values() {
                    let camera = cameras.get(&image.camera_id).ok_or_else(|| DbError {
                        path: path.to_path_buf(),
                        kind: super::colmap_db::DbErrorKind::BadRow {
                            table: "images",
                            key: "image_id",
                            id: i64::from(image.id.0),
                            what: format!("camera {} is not in table cameras", image.camera_id),
                        },
                    })?;
                    pairs.push((image.name.as_str(), &camera.camera));
                }
                Some(check_image_sizes(dir, pairs)?)
            }
            None => None,
        };
        let mean_keypoints_per_image = if counts.images == 0 {
            0.0
        } else {
            counts.keypoints as f64 / counts.images as f64
        };
        Ok(Summary::Database(DatabaseSummary {
            path: path.to_path_buf(),
            counts,
            mean_keypoints_per_image,
            images_checked,
        }))
    } else {
        // "No such file" only when there is none: a device, a FIFO or a symlink loop is named.
        let found = std::fs::metadata(path).and_then(|_| super::check_input_file(path));
        Err(match found {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => SummaryError::Io {
                path: path.to_path_buf(),
                source: e,
            },
            _ => SummaryError::NotFound(path.to_path_buf()),
        })
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Summary::Database(s) => {
                let c = &s.counts;
                writeln!(f, "COLMAP database {}", s.path.display())?;
                writeln!(f, "  cameras: {}", c.cameras)?;
                writeln!(f, "  images: {}", c.images)?;
                writeln!(
                    f,
                    "  keypoints: {} total, {:.1} per image",
                    c.keypoints, s.mean_keypoints_per_image
                )?;
                writeln!(
                    f,
                    "  matched pairs: {} ({} matches)",
                    c.matched_pairs, c.matches
                )?;
                let total: u64 = c.two_view_geometries.values().sum();
                writeln!(
                    f,
                    "  two-view geometries: {total} ({} inlier matches)",
                    c.inlier_matches
                )?;
                for (config, n) in &c.two_view_geometries {
                    if *n > 0 {
                        writeln!(f, "    {config}: {n}")?;
                    }
                }
                if let Some(n) = s.images_checked {
                    writeln!(f, "  image files checked: {n}")?;
                }
            }
            Summary::Model(s) => {
                let st = &s.stats;
                writeln!(
                    f,
                    "COLMAP sparse model {} ({:?})",
                    s.path.display(),
                    s.format
                )?;
                writeln!(f, "  cameras: {}", st.cameras)?;
                writeln!(f, "  registered images: {}", st.registered_images)?;
                writeln!(f, "  points: {}", st.points)?;
                writeln!(f, "  observations: {}", st.observations)?;
                writeln!(f, "  mean track length: {:.6}", st.mean_track_length)?;
                writeln!(
                    f,
                    "  mean observations per image: {:.6}",
                    st.mean_observations_per_image
                )?;
                writeln!(
                    f,
                    "  mean reprojection error: {:.6} px (recomputed), {:.6} px (stored)",
                    st.mean_reprojection_error_px, st.mean_stored_error_px
                )?;
                if let Some(n) = s.images_checked {
                    writeln!(f, "  image files checked: {n}")?;
                }
            }
        }
        Ok(())
    }
}
