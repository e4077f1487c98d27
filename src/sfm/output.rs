//! What `glomesh sfm` leaves on disk: point colours from the photos, and the output directory
//! (`OUTPUT/0` binary model like COLMAP's mapper, optionally `OUTPUT/0-txt`, and `OUTPUT/sfm.json`).

use std::path::{Path, PathBuf};

use nalgebra::Vector2;

use crate::io::colmap_model::{write_model, ModelError, ModelFormat, Point2D, SparseModel};
use crate::io::images::{read_rgb8, ImageError, ImageErrorKind};

use super::mapper::SfmResult;

/// Grey, as COLMAP leaves points it has no colour for (before [`colour_points`]).
pub(crate) const GREY: [u8; 3] = [128, 128, 128];

/// Every keypoint of every image as a `Point2D` that observes no point yet.
pub(crate) fn unmatched_points2d(keypoints: &[impl AsRef<[Vector2<f64>]>]) -> Vec<Vec<Point2D>> {
    keypoints
        .iter()
        .map(|kps| {
            kps.as_ref()
                .iter()
                .map(|&xy| Point2D {
                    xy,
                    point3d_id: None,
                })
                .collect()
        })
        .collect()
}

/// Colours every point with the mean, over its track, of the photo's colour at the observation
/// (bilinear at the pixel centre convention of SPEC §0: pixel (u, v) covers [u, u+1) × [v, v+1)).
pub fn colour_points(model: &mut SparseModel, images_dir: &Path) -> Result<(), ImageError> {
    let mut sums: std::collections::BTreeMap<_, ([f64; 3], usize)> = Default::default();
    for image in model.images.values() {
        let path = images_dir.join(&image.name);
        let photo = read_rgb8(&path)?;
        let (w, h) = photo.dimensions();
        // Keypoints are in the camera's pixels: a photo of another size would be sampled at
        // the wrong places (a resized folder, another set's image of the same name).
        if let Some(camera) = model.cameras.get(&image.camera_id) {
            if (u64::from(w), u64::from(h)) != (camera.width, camera.height) {
                return Err(ImageError {
                    path,
                    kind: ImageErrorKind::SizeMismatch {
                        width: w,
                        height: h,
                        camera_id: camera.id.0,
                        camera_width: camera.width,
                        camera_height: camera.height,
                    },
                });
            }
        }
        if w == 0 || h == 0 {
            continue;
        }
        let sample = |x: f64, y: f64| -> [f64; 3] {
            // Pixel centres at +0.5: shift to integer-centred coordinates, clamp to the image.
            let fx = (x - 0.5).clamp(0.0, f64::from(w - 1));
            let fy = (y - 0.5).clamp(0.0, f64::from(h - 1));
            let (x0, y0) = (fx.floor() as u32, fy.floor() as u32);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (ax, ay) = (fx - f64::from(x0), fy - f64::from(y0));
            let mut out = [0.0; 3];
            for (px, py, weight) in [
                (x0, y0, (1.0 - ax) * (1.0 - ay)),
                (x1, y0, ax * (1.0 - ay)),
                (x0, y1, (1.0 - ax) * ay),
                (x1, y1, ax * ay),
            ] {
                let p = photo.get_pixel(px, py);
                for (o, &v) in out.iter_mut().zip(&p.0) {
                    *o += weight * f64::from(v);
                }
            }
            out
        };
        for p in &image.points2d {
            if let Some(id) = p.point3d_id {
                let rgb = sample(p.xy.x, p.xy.y);
                let entry = sums.entry(id).or_insert(([0.0; 3], 0));
                for (sum, value) in entry.0.iter_mut().zip(rgb) {
                    *sum += value;
                }
                entry.1 += 1;
            }
        }
    }
    for (id, (sum, n)) in sums {
        if let Some(point) = model.points.get_mut(&id) {
            point.rgb = sum.map(|s| (s / n as f64).round().clamp(0.0, 255.0) as u8);
        }
    }
    Ok(())
}

/// An output-directory error, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// Where [`write_sfm_output`] put things.
#[derive(Clone, Debug)]
pub struct OutputPaths {
    pub model: PathBuf,
    pub text_model: Option<PathBuf>,
    pub stats: PathBuf,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Files a COLMAP model directory holds (what `write_model` writes, and COLMAP's
/// `project.ini`); anything else in a model directory about to be replaced is a user's file.
const MODEL_FILES: [&str; 7] = [
    "cameras.bin",
    "images.bin",
    "points3D.bin",
    "cameras.txt",
    "images.txt",
    "points3D.txt",
    "project.ini",
];

/// Refuses to replace `dir` when it holds anything but a model's files: replacing it would
/// delete them.
fn check_replaceable(dir: &Path) -> Result<(), OutputError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(()); // absent (or not a directory: the rename will say so)
    };
    for entry in entries {
        let entry = entry.map_err(io_error(dir))?;
        let name = entry.file_name();
        if !MODEL_FILES.iter().any(|f| name == *f) {
            return Err(OutputError::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    format!(
                        "holds {}, which is not part of a COLMAP model and would be deleted by \
                         replacing the model; move it or choose another output",
                        name.to_string_lossy()
                    ),
                ),
            });
        }
    }
    Ok(())
}

/// A run's outputs, written to temp siblings first and moved into place together only when all
/// of them were written: a failed run (a full disk included) leaves the previous run's files as
/// they were and no temp file behind.
#[derive(Default)]
pub(crate) struct StagedOutputs {
    /// (temp path, final path)
    staged: Vec<(PathBuf, PathBuf)>,
}

impl StagedOutputs {
    /// Stages a model directory for `dir` (refused when `dir` holds a user's files).
    pub fn model(
        &mut self,
        dir: &Path,
        model: &SparseModel,
        format: ModelFormat,
    ) -> Result<(), OutputError> {
        // A file there would fail the commit half-way, after other outputs were moved.
        if dir.exists() && !dir.is_dir() {
            return Err(OutputError::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotADirectory,
                    "is a file, expected a model directory (move it or choose another output)",
                ),
            });
        }
        check_replaceable(dir)?;
        let tmp = crate::io::temp_sibling(dir);
        self.staged.push((tmp.clone(), dir.to_path_buf()));
        remove_path(&tmp).map_err(io_error(&tmp))?;
        write_model(&tmp, model, format)?;
        Ok(())
    }

    /// Stages a file for `path` (refused up front when `path` is a directory, so that the
    /// commit does not stop half-way).
    pub fn file(&mut self, path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
        if path.is_dir() {
            return Err(OutputError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "is a directory, expected a file",
                ),
            });
        }
        let tmp = crate::io::temp_sibling(path);
        self.staged.push((tmp.clone(), path.to_path_buf()));
        std::fs::write(&tmp, bytes).map_err(io_error(path))
    }

    /// Moves every staged output into place, replacing what was there, journaled so that a
    /// kill half-way is completed by the next run ([`super::output_commit`]). On an error
    /// before the journal is written the staged temps are removed (by `Drop`); after it they
    /// stay for the next run to complete the moves.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let staged = std::mem::take(&mut self.staged);
        let first = staged.first().map(|(_, p)| p.clone()).unwrap_or_default();
        super::output_commit::commit(&staged).map_err(io_error(&first))
    }
}

impl Drop for StagedOutputs {
    /// Whatever was staged and not committed (an error on the way) is removed.
    fn drop(&mut self) {
        for (tmp, _) in &self.staged {
            let _ = remove_path(tmp);
        }
    }
}

/// Removes a file or directory tree; absent is fine.
pub(crate) fn remove_path(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Writes `output/0` (binary), `output/0-txt` (text, when `text`), and `output/sfm.json`, all
/// or none ([`StagedOutputs`]). Without `text`, a `0-txt` left by an earlier run is removed: it
/// would describe another model.
pub fn write_sfm_output(
    output: &Path,
    result: &SfmResult,
    text: bool,
) -> Result<OutputPaths, OutputError> {
    std::fs::create_dir_all(output).map_err(io_error(output))?;
    super::output_commit::recover(output, &["0", "0-txt", "sfm.json"]).map_err(io_error(output))?;
    let model = output.join("0");
    let text_dir = output.join("0-txt");
    let stats = output.join("sfm.json");
    let mut staged = StagedOutputs::default();
    staged.model(&model, &result.model, ModelFormat::Binary)?;
    if text {
        staged.model(&text_dir, &result.model, ModelFormat::Text)?;
    } else {
        check_replaceable(&text_dir)?;
    }
    let json = serde_json::to_vec_pretty(&result.stats).map_err(|source| OutputError::Json {
        path: stats.clone(),
        source,
    })?;
    staged.file(&stats, &json)?;
    staged.commit()?;
    if !text && text_dir.is_dir() {
        std::fs::remove_dir_all(&text_dir).map_err(io_error(&text_dir))?;
    }
    Ok(OutputPaths {
        model,
        text_model: text.then_some(text_dir),
        stats,
    })
}
