//! What `glomesh sfm` leaves on disk: point colours from the photos, and the output directory
//! (`OUTPUT/0` binary model like COLMAP's mapper, optionally `OUTPUT/0-txt`, and `OUTPUT/sfm.json`).

use std::path::{Path, PathBuf};

use nalgebra::Vector2;

use crate::io::colmap_model::{write_model, ModelError, ModelFormat, Point2D, SparseModel};
use crate::io::images::{read_rgb8, ImageError};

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
        let photo = read_rgb8(images_dir.join(&image.name))?;
        let (w, h) = photo.dimensions();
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

/// Writes `dir` as a whole model directory atomically: into a temp sibling, then renamed over any
/// old one (a reader sees the old model or the new one, never a mix).
pub(crate) fn write_model_dir(
    dir: &Path,
    model: &SparseModel,
    format: ModelFormat,
) -> Result<(), OutputError> {
    let tmp = crate::io::temp_sibling(dir);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_error(&tmp))?;
    }
    write_model(&tmp, model, format)?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(io_error(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io_error(dir))
}

/// Writes `output/0` (binary), `output/0-txt` (text, when `text`), and `output/sfm.json`.
pub fn write_sfm_output(
    output: &Path,
    result: &SfmResult,
    text: bool,
) -> Result<OutputPaths, OutputError> {
    std::fs::create_dir_all(output).map_err(io_error(output))?;
    let model = output.join("0");
    write_model_dir(&model, &result.model, ModelFormat::Binary)?;
    let text_model = if text {
        let dir = output.join("0-txt");
        write_model_dir(&dir, &result.model, ModelFormat::Text)?;
        Some(dir)
    } else {
        None
    };
    let stats = output.join("sfm.json");
    let json = serde_json::to_vec_pretty(&result.stats).map_err(|source| OutputError::Json {
        path: stats.clone(),
        source,
    })?;
    crate::io::write_atomic(&stats, &json).map_err(io_error(&stats))?;
    Ok(OutputPaths {
        model,
        text_model,
        stats,
    })
}
