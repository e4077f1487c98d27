//! Rendered images to PNG: RGB as is, depth and normals colour-mapped, for `glomesh render`.
//!
//! Every file is encoded in memory and written atomically ([`crate::io::write_atomic`]).

use std::path::{Path, PathBuf};

use super::reference::RenderOutput;

/// Failure to encode or write one image.
#[derive(Debug, thiserror::Error)]
pub enum ImageWriteError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: PNG encoding failed: {source}", path.display())]
    Encode {
        path: PathBuf,
        source: image::ImageError,
    },
}

/// Options for the colour maps.
#[derive(Clone, Debug, PartialEq)]
pub struct ColorMapOptions {
    /// Pixels whose alpha is below this have no depth or normal (drawn black).
    pub min_alpha: f64,
    /// The depth map spans these percentiles of the covered pixels' depths, so that a few
    /// far-away floaters do not flatten the rest of the scene.
    pub depth_percentiles: (f64, f64),
}

impl Default for ColorMapOptions {
    fn default() -> Self {
        Self {
            min_alpha: 0.5,
            depth_percentiles: (0.02, 0.98),
        }
    }
}

/// Anchors of a blue → cyan → green → yellow → red map (near = blue), linearly interpolated.
const DEPTH_ANCHORS: [[f64; 3]; 7] = [
    [0.19, 0.07, 0.23],
    [0.27, 0.42, 0.89],
    [0.16, 0.74, 0.92],
    [0.20, 0.95, 0.55],
    [0.76, 0.94, 0.20],
    [0.98, 0.59, 0.13],
    [0.60, 0.05, 0.02],
];

/// The depth colour map at `t ∈ [0, 1]` (clamped).
pub fn depth_color(t: f64) -> [f64; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (DEPTH_ANCHORS.len() - 1) as f64;
    let k = (x.floor() as usize).min(DEPTH_ANCHORS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (DEPTH_ANCHORS[k], DEPTH_ANCHORS[k + 1]);
    [0, 1, 2].map(|c| a[c] + f * (b[c] - a[c]))
}

fn to_u8(v: f64) -> u8 {
    if v.is_finite() {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    } else {
        0
    }
}

/// RGB (values in [0, 1], clamped) as 8-bit pixels.
pub fn rgb_pixels(out: &RenderOutput) -> Vec<u8> {
    out.rgb.iter().flat_map(|c| c.map(to_u8)).collect()
}

/// Depth (`median` or expected) colour-mapped between the chosen percentiles; uncovered black.
pub fn depth_pixels(out: &RenderOutput, median: bool, options: &ColorMapOptions) -> Vec<u8> {
    let depth = if median {
        &out.median_depth
    } else {
        &out.expected_depth
    };
    let covered = |i: usize| out.alpha[i] >= options.min_alpha && depth[i] > 0.0;
    let mut values: Vec<f64> = (0..depth.len())
        .filter(|&i| covered(i))
        .map(|i| depth[i])
        .collect();
    values.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        let k = ((values.len().saturating_sub(1)) as f64 * q).round() as usize;
        values.get(k).copied().unwrap_or(0.0)
    };
    let (near, far) = (
        pick(options.depth_percentiles.0),
        pick(options.depth_percentiles.1),
    );
    let span = (far - near).max(f64::MIN_POSITIVE);
    (0..depth.len())
        .flat_map(|i| {
            if covered(i) {
                depth_color((depth[i] - near) / span).map(to_u8)
            } else {
                [0; 3]
            }
        })
        .collect()
}

/// Camera-frame normals (x right, y down, z forward), normalized, as `0.5·n + 0.5`; uncovered
/// black.
pub fn normal_pixels(out: &RenderOutput, options: &ColorMapOptions) -> Vec<u8> {
    out.normal
        .iter()
        .zip(&out.alpha)
        .flat_map(|(n, &a)| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if a < options.min_alpha || len <= 0.0 || !len.is_finite() {
                [0; 3]
            } else {
                n.map(|v| to_u8(0.5 * v / len + 0.5))
            }
        })
        .collect()
}

/// Writes 8-bit RGB `pixels` (`width·height·3`) as a PNG, atomically.
pub fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    pixels: &[u8],
) -> Result<(), ImageWriteError> {
    let mut bytes = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut bytes),
        pixels,
        width as u32,
        height as u32,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|source| ImageWriteError::Encode {
        path: path.to_path_buf(),
        source,
    })?;
    crate::io::write_atomic(path, &bytes).map_err(|source| ImageWriteError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn output(depths: &[f64], alphas: &[f64]) -> RenderOutput {
        let n = depths.len();
        RenderOutput {
            width: n,
            height: 1,
            rgb: vec![[0.25, 1.5, -1.0]; n],
            alpha: alphas.to_vec(),
            expected_depth: depths.to_vec(),
            median_depth: depths.to_vec(),
            normal: vec![[0.0, 0.0, -2.0]; n],
        }
    }

    #[test]
    fn depth_map_spans_near_blue_to_far_red_and_blacks_out_uncovered() {
        let out = output(&[1.0, 2.0, 3.0, 9.0], &[1.0, 1.0, 1.0, 0.1]);
        let options = ColorMapOptions {
            depth_percentiles: (0.0, 1.0),
            ..Default::default()
        };
        let px = depth_pixels(&out, true, &options);
        assert_eq!(&px[0..3], &DEPTH_ANCHORS[0].map(to_u8));
        assert_eq!(&px[6..9], &DEPTH_ANCHORS[6].map(to_u8));
        assert_eq!(&px[9..12], &[0, 0, 0], "alpha 0.1 is uncovered");
        assert_eq!(depth_color(0.5), DEPTH_ANCHORS[3]);
    }

    #[test]
    fn rgb_and_normals_are_clamped_and_normalized() {
        let out = output(&[1.0], &[1.0]);
        assert_eq!(rgb_pixels(&out), vec![64, 255, 0]);
        assert_eq!(
            normal_pixels(&out, &ColorMapOptions::default()),
            vec![128, 128, 0]
        );
    }

    #[test]
    fn png_round_trips() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("x.png");
        let pixels: Vec<u8> = (0..2 * 3 * 3).map(|v| (v * 10) as u8).collect();
        write_png(&path, 2, 3, &pixels).expect("write");
        let img = image::open(&path).expect("read").to_rgb8();
        assert_eq!(img.dimensions(), (2, 3));
        assert_eq!(img.into_raw(), pixels);
    }
}
