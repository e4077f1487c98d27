//! Object masks for path F, in COLMAP's convention (`--ImageReader.mask_path`): one mask per
//! photo, `<photo name>.png`, of the photo's size; a keypoint on a pixel whose mask is 0 is
//! dropped after extraction, as COLMAP drops SIFT features (so a photo keeps fewer than
//! `max_keypoints`). `reconstruct --masks` finds and binarizes a user's masks first
//! ([`crate::pipeline::masks`]) and hands their COLMAP-named copies here.

use std::path::{Path, PathBuf};

use super::xfeat::{XFeatFeatures, DESCRIPTOR_DIM};

/// `dir/<photo name>.png`.
pub fn mask_path(dir: &Path, photo: &Path) -> PathBuf {
    let name = photo.file_name().unwrap_or_default().to_string_lossy();
    dir.join(format!("{name}.png"))
}

/// Why a photo's mask cannot be used: its path and the reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct MaskError {
    pub path: PathBuf,
    pub message: String,
}

/// Checks, before any work, that every photo has its mask with the photo's size (headers only).
pub fn check_masks(dir: &Path, photos: &[PathBuf]) -> Result<(), MaskError> {
    for photo in photos {
        let path = mask_path(dir, photo);
        let size = |p: &Path| crate::io::images::image_size(p).map_err(|e| e.kind.to_string());
        let mask = size(&path).map_err(|message| MaskError {
            message: format!("the mask of {}: {message}", photo.display()),
            path: path.clone(),
        })?;
        let image = size(photo).map_err(|message| MaskError {
            path: photo.clone(),
            message,
        })?;
        if mask != image {
            return Err(MaskError {
                message: format!(
                    "{}×{}, but its photo {} is {}×{}",
                    mask.0,
                    mask.1,
                    photo.display(),
                    image.0,
                    image.1
                ),
                path,
            });
        }
    }
    Ok(())
}

/// Reads `photo`'s mask from `dir` (grey, or a cut-out's alpha).
pub fn read_mask(dir: &Path, photo: &Path) -> Result<image::GrayImage, MaskError> {
    let path = mask_path(dir, photo);
    crate::io::images::read_mask8(&path).map_err(|e| MaskError {
        message: e.kind.to_string(),
        path,
    })
}

/// The features whose keypoint falls on a non-zero mask pixel (XFeat's keypoints are in the
/// photo's pixels with pixel centres at integers: the nearest pixel decides).
pub fn keep_inside(features: XFeatFeatures, mask: &image::GrayImage) -> XFeatFeatures {
    let (w, h) = mask.dimensions();
    let inside = |[x, y]: [f32; 2]| {
        let px = (x.round().max(0.0) as u32).min(w.saturating_sub(1));
        let py = (y.round().max(0.0) as u32).min(h.saturating_sub(1));
        mask.get_pixel(px, py).0[0] != 0
    };
    let mut kept = XFeatFeatures {
        image_size: features.image_size,
        ..XFeatFeatures::default()
    };
    for (i, &xy) in features.keypoints.iter().enumerate() {
        if inside(xy) {
            kept.keypoints.push(xy);
            kept.scores.push(features.scores[i]);
            kept.descriptors.extend_from_slice(
                &features.descriptors[i * DESCRIPTOR_DIM..(i + 1) * DESCRIPTOR_DIM],
            );
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keypoints_on_zero_pixels_are_dropped_with_their_rows() {
        let features = XFeatFeatures {
            keypoints: vec![[0.4, 0.0], [1.6, 1.0], [3.0, 1.2], [-1.0, 9.0]],
            scores: vec![0.9, 0.8, 0.7, 0.6],
            descriptors: (0..4 * DESCRIPTOR_DIM).map(|v| v as f32).collect(),
            image_size: (4, 2),
        };
        // Columns 0 and 3 are object; 1 and 2 background.
        let mask =
            image::GrayImage::from_fn(4, 2, |x, _| image::Luma([if x % 3 == 0 { 255 } else { 0 }]));
        let kept = keep_inside(features, &mask);
        // (0.4, 0) → pixel 0; (1.6, 1) → 2, dropped; (3, 1.2) → 3; (−1, 9) clamps to (0, 1).
        assert_eq!(kept.keypoints, vec![[0.4, 0.0], [3.0, 1.2], [-1.0, 9.0]]);
        assert_eq!(kept.scores, vec![0.9, 0.7, 0.6]);
        assert_eq!(
            kept.descriptors[DESCRIPTOR_DIM],
            (2 * DESCRIPTOR_DIM) as f32
        );
        assert_eq!(kept.descriptors.len(), 3 * DESCRIPTOR_DIM);
        assert_eq!(kept.image_size, (4, 2));
    }
}
