//! Training views: a COLMAP model's images as pinhole cameras at the training resolution, with
//! their target images in the renderer's RGBA layout.
//!
//! Models with distortion are undistorted first ([`pinhole_model`]): each camera becomes a
//! PINHOLE camera with the same focal lengths, principal point and size, its images are resampled
//! (bilinear) and its keypoints moved, so the renderer and the joint-BA term both see an ideal
//! pinhole. Downscaling by an integer factor `s` averages `s×s` blocks and divides the
//! intrinsics by `s`, exact in COLMAP's pixel convention (pixel centres at `i + 0.5`).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector2};

use crate::camera::{Camera, CameraModel};
use crate::io::colmap_model::SparseModel;
use crate::splat::camera::Pinhole;

/// How images become training targets.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewOptions {
    /// Integer downscale factor of images and intrinsics (1 = full size).
    pub downscale: u32,
    /// Colour composited under transparent pixels, linear in [0, 1] (NeRF-synthetic scenes are
    /// evaluated on white, so `[1, 1, 1]` there; 3DGS's `--white_background`).
    pub background: [f32; 3],
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            downscale: 1,
            background: [0.0; 3],
        }
    }
}

/// One training or evaluation view.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingView {
    pub image_id: crate::ids::ImageId,
    pub name: String,
    /// The model's (SfM) pose.
    pub cam_from_world: Isometry3<f64>,
    pub camera: Pinhole,
    /// `width·height` RGBA pixels, alpha 1 (the background is composited in).
    pub target: Vec<[f32; 4]>,
}

/// Bad views.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("downscale factor must be at least 1")]
    Downscale,
    #[error("image {name}: camera {camera} is missing from the model")]
    MissingCamera { name: String, camera: u32 },
    #[error(transparent)]
    Image(#[from] crate::io::images::ImageError),
    #[error(
        "{}: image is {width}x{height} but its camera {camera} is {camera_width}x{camera_height}",
        path.display()
    )]
    SizeMismatch {
        path: PathBuf,
        width: u32,
        height: u32,
        camera: u32,
        camera_width: u64,
        camera_height: u64,
    },
    #[error("image {name} is smaller than the downscale factor {downscale}")]
    TooSmall { name: String, downscale: u32 },
}

/// The model with every camera made PINHOLE (same size, focal lengths, principal point) and
/// keypoints undistorted to match; the images themselves are resampled in [`load_views`].
pub fn pinhole_model(model: &SparseModel) -> SparseModel {
    let mut out = model.clone();
    for image in out.images.values_mut() {
        let Some(camera) = model.cameras.get(&image.camera_id) else {
            continue;
        };
        if !camera.model.has_distortion() {
            continue;
        }
        let (fx, fy) = camera.focal();
        let (cx, cy) = camera.principal_point();
        for p in &mut image.points2d {
            let n = camera.image_to_normalized(p.xy);
            p.xy = Vector2::new(fx * n.x + cx, fy * n.y + cy);
        }
    }
    for camera in out.cameras.values_mut() {
        *camera = ideal_pinhole(camera);
    }
    out
}

fn ideal_pinhole(camera: &Camera) -> Camera {
    let (fx, fy) = camera.focal();
    let (cx, cy) = camera.principal_point();
    Camera {
        id: camera.id,
        model: CameraModel::Pinhole,
        width: camera.width,
        height: camera.height,
        params: vec![fx, fy, cx, cy],
    }
}

/// Loads the target image of every registered image of `model` (image-id order) from
/// `images_dir`, undistorted and downscaled (module docs).
pub fn load_views(
    model: &SparseModel,
    images_dir: &Path,
    options: &ViewOptions,
) -> Result<Vec<TrainingView>, ViewError> {
    if options.downscale == 0 {
        return Err(ViewError::Downscale);
    }
    let mut views = Vec::with_capacity(model.images.len());
    for image in model.images.values() {
        let camera =
            model
                .cameras
                .get(&image.camera_id)
                .ok_or_else(|| ViewError::MissingCamera {
                    name: image.name.clone(),
                    camera: image.camera_id.0,
                })?;
        let path = images_dir.join(&image.name);
        let rgba = crate::io::images::read_rgba_f32(&path)?;
        let (width, height) = rgba.dimensions();
        if u64::from(width) != camera.width || u64::from(height) != camera.height {
            return Err(ViewError::SizeMismatch {
                path,
                width,
                height,
                camera: camera.id.0,
                camera_width: camera.width,
                camera_height: camera.height,
            });
        }
        let bg = options.background;
        let mut pixels: Vec<[f32; 3]> = rgba
            .pixels()
            .map(|p| {
                let a = p[3];
                [0, 1, 2].map(|c| p[c] * a + bg[c] * (1.0 - a))
            })
            .collect();
        if camera.model.has_distortion() {
            pixels = undistort_image(&pixels, camera);
        }
        let s = options.downscale as usize;
        let (w, h) = (width as usize / s, height as usize / s);
        if w == 0 || h == 0 {
            return Err(ViewError::TooSmall {
                name: image.name.clone(),
                downscale: options.downscale,
            });
        }
        let target = downscale(&pixels, width as usize, s, w, h);
        let (fx, fy) = camera.focal();
        let (cx, cy) = camera.principal_point();
        let sf = s as f64;
        views.push(TrainingView {
            image_id: image.id,
            name: image.name.clone(),
            cam_from_world: image.cam_from_world,
            camera: Pinhole {
                fx: fx / sf,
                fy: fy / sf,
                cx: cx / sf,
                cy: cy / sf,
                width: w,
                height: h,
            },
            target,
        });
    }
    Ok(views)
}

/// Resamples a distorted image to the ideal pinhole of the same intrinsics: each output pixel
/// centre is distorted into the source and sampled bilinearly (edges clamped).
fn undistort_image(pixels: &[[f32; 3]], camera: &Camera) -> Vec<[f32; 3]> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (fx, fy) = camera.focal();
    let (cx, cy) = camera.principal_point();
    let mut out = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let n = Vector2::new((i as f64 + 0.5 - cx) / fx, (j as f64 + 0.5 - cy) / fy);
            let src = camera.normalized_to_image(n);
            out.push(bilinear(pixels, w, h, src.x - 0.5, src.y - 0.5));
        }
    }
    out
}

/// Bilinear sample at continuous index coordinates `(x, y)` (pixel `(i, j)` at `(i, j)`).
fn bilinear(pixels: &[[f32; 3]], w: usize, h: usize, x: f64, y: f64) -> [f32; 3] {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let p = |i: usize, j: usize| pixels[j * w + i];
    [0, 1, 2].map(|c| {
        let top = p(x0, y0)[c] * (1.0 - fx) + p(x1, y0)[c] * fx;
        let bottom = p(x0, y1)[c] * (1.0 - fx) + p(x1, y1)[c] * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

/// Averages `s×s` blocks of a `src_width`-wide image into `w × h` RGBA pixels (alpha 1).
fn downscale(pixels: &[[f32; 3]], src_width: usize, s: usize, w: usize, h: usize) -> Vec<[f32; 4]> {
    let norm = 1.0 / (s * s) as f32;
    let mut out = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let mut sum = [0.0f32; 3];
            for dj in 0..s {
                for di in 0..s {
                    let p = pixels[(j * s + dj) * src_width + i * s + di];
                    for c in 0..3 {
                        sum[c] += p[c];
                    }
                }
            }
            out.push([sum[0] * norm, sum[1] * norm, sum[2] * norm, 1.0]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downscale_averages_blocks_and_crops_the_remainder() {
        // 5×2 image, s = 2 → 2×1.
        let pixels: Vec<[f32; 3]> = (0..10).map(|v| [v as f32, 0.0, 1.0]).collect();
        let out = downscale(&pixels, 5, 2, 2, 1);
        assert_eq!(out, vec![[3.0, 0.0, 1.0, 1.0], [5.0, 0.0, 1.0, 1.0]]);
    }

    #[test]
    fn undistortion_inverts_the_camera_model() {
        // A smooth image f(u, v) = u + 2v in source pixels; after undistortion, pixel (i, j)
        // must hold f at the distorted position of its centre.
        let camera = Camera {
            id: crate::ids::CameraId(1),
            model: CameraModel::SimpleRadial,
            width: 40,
            height: 30,
            params: vec![35.0, 20.0, 15.0, -0.2],
        };
        let pixels: Vec<[f32; 3]> = (0..30 * 40)
            .map(|k| {
                let (i, j) = ((k % 40) as f32, (k / 40) as f32);
                [i + 2.0 * j, 0.0, 0.0]
            })
            .collect();
        let out = undistort_image(&pixels, &camera);
        let (i, j) = (30usize, 25usize);
        let n = Vector2::new(
            (i as f64 + 0.5 - 20.0) / 35.0,
            (j as f64 + 0.5 - 15.0) / 35.0,
        );
        let src = camera.normalized_to_image(n);
        let expected = (src.x - 0.5) + 2.0 * (src.y - 0.5);
        assert!((out[j * 40 + i][0] as f64 - expected).abs() < 1e-3);
        assert!((src - Vector2::new(i as f64 + 0.5, j as f64 + 0.5)).norm() > 0.5);
    }
}
