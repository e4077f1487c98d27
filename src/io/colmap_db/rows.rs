//! The rows a COLMAP database holds, as plain values (reading and writing them is the parent
//! module's and [`super::DatabaseWriter`]'s job).

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::ids::{CameraId, ImageId};

use super::DESCRIPTOR_DIM;

/// A camera row: the intrinsics and whether the focal length is a trusted prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DbCamera {
    pub camera: Camera,
    /// `prior_focal_length`: the focal came from EXIF (or the user), not a default guess.
    pub prior_focal_length: bool,
}

/// An image row. Priors are NULL (`None`) unless known; COLMAP 3.8 puts GPS (lat, lon, alt)
/// into `prior_t*` when the EXIF has it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DbImage {
    pub id: ImageId,
    pub name: String,
    pub camera_id: CameraId,
    /// prior_qw, prior_qx, prior_qy, prior_qz.
    pub prior_q: [Option<f64>; 4],
    /// prior_tx, prior_ty, prior_tz.
    pub prior_t: [Option<f64>; 3],
}

impl DbImage {
    pub fn new(id: ImageId, name: impl Into<String>, camera_id: CameraId) -> Self {
        DbImage {
            id,
            name: name.into(),
            camera_id,
            prior_q: [None; 4],
            prior_t: [None; 3],
        }
    }
}

/// Keypoints of one image: rows of `cols` f32 (2: x,y; 4: x,y,scale,orientation;
/// 6: x,y,a11,a12,a21,a22), pixel coordinates with the top-left pixel centre at (0.5, 0.5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keypoints {
    pub cols: usize,
    /// Row-major, `len() * cols` values.
    pub data: Vec<f32>,
}

impl Keypoints {
    /// Keypoints with only positions (cols = 2).
    pub fn from_xy(xy: &[[f32; 2]]) -> Self {
        Keypoints {
            cols: 2,
            data: xy.iter().flatten().copied().collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.cols).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The full row of keypoint `i` (x, y, then the shape values).
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Position of keypoint `i` in pixels.
    pub fn xy(&self, i: usize) -> [f32; 2] {
        [self.data[i * self.cols], self.data[i * self.cols + 1]]
    }
}

/// Descriptors of one image, rows × `cols` u8: SIFT's 128, or path F's 64 XFeat values quantized
/// by [`Descriptors::from_unit_f32`] (COLMAP stores every descriptor as uint8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Descriptors {
    pub cols: usize,
    pub data: Vec<u8>,
}

impl Descriptors {
    /// SIFT descriptors (128 columns).
    pub fn sift(data: Vec<u8>) -> Self {
        Descriptors {
            cols: DESCRIPTOR_DIM,
            data,
        }
    }

    /// L2-normalized f32 descriptors (components in [−1, 1]) as u8: round(127.5·(v + 1)).
    pub fn from_unit_f32(values: &[f32], cols: usize) -> Self {
        let data = values
            .iter()
            .map(|v| (127.5 * (v.clamp(-1.0, 1.0) + 1.0)).round() as u8)
            .collect();
        Descriptors { cols, data }
    }

    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.cols).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn row(&self, i: usize) -> &[u8] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
}

/// `TwoViewGeometry::ConfigurationType` in COLMAP 3.8.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum TwoViewConfig {
    Undefined = 0,
    Degenerate = 1,
    Calibrated = 2,
    Uncalibrated = 3,
    Planar = 4,
    Panoramic = 5,
    PlanarOrPanoramic = 6,
    Watermark = 7,
    Multiple = 8,
}

impl TwoViewConfig {
    pub const ALL: [TwoViewConfig; 9] = [
        TwoViewConfig::Undefined,
        TwoViewConfig::Degenerate,
        TwoViewConfig::Calibrated,
        TwoViewConfig::Uncalibrated,
        TwoViewConfig::Planar,
        TwoViewConfig::Panoramic,
        TwoViewConfig::PlanarOrPanoramic,
        TwoViewConfig::Watermark,
        TwoViewConfig::Multiple,
    ];

    pub fn from_id(id: i64) -> Option<Self> {
        Self::ALL.into_iter().find(|c| *c as i64 == id)
    }

    /// COLMAP's name for the configuration.
    pub fn name(self) -> &'static str {
        match self {
            TwoViewConfig::Undefined => "UNDEFINED",
            TwoViewConfig::Degenerate => "DEGENERATE",
            TwoViewConfig::Calibrated => "CALIBRATED",
            TwoViewConfig::Uncalibrated => "UNCALIBRATED",
            TwoViewConfig::Planar => "PLANAR",
            TwoViewConfig::Panoramic => "PANORAMIC",
            TwoViewConfig::PlanarOrPanoramic => "PLANAR_OR_PANORAMIC",
            TwoViewConfig::Watermark => "WATERMARK",
            TwoViewConfig::Multiple => "MULTIPLE",
        }
    }
}

/// Matches of an image pair: rows of (index in image 1, index in image 2), image 1 < image 2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairMatches {
    pub image_id1: ImageId,
    pub image_id2: ImageId,
    pub matches: Vec<[u32; 2]>,
}

/// A verified two-view geometry. COLMAP 3.8 always stores F, E, H, qvec and tvec (zeros where
/// not estimated); a NULL or empty blob reads as `None`.
#[derive(Clone, Debug, PartialEq)]
pub struct TwoViewGeometry {
    pub image_id1: ImageId,
    pub image_id2: ImageId,
    pub config: TwoViewConfig,
    pub inlier_matches: Vec<[u32; 2]>,
    pub f: Option<Matrix3<f64>>,
    pub e: Option<Matrix3<f64>>,
    pub h: Option<Matrix3<f64>>,
    /// Relative rotation image 2 from image 1, quaternion w, x, y, z.
    pub qvec: Option<[f64; 4]>,
    pub tvec: Option<Vector3<f64>>,
}

/// Row counts, as cheap aggregate queries.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DbCounts {
    pub cameras: u64,
    pub images: u64,
    pub keypoints: u64,
    /// Rows of `matches` with at least one match.
    pub matched_pairs: u64,
    pub matches: u64,
    /// Number of two-view geometries per configuration (all 9, zero included).
    pub two_view_geometries: BTreeMap<String, u64>,
    pub inlier_matches: u64,
}
