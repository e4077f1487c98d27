//! COLMAP 3.8 sparse models (`cameras`, `images`, `points3D`), binary and text (SPEC §1).
//!
//! Reading then writing either format gives back the same bytes: numbers in text are printed as
//! C++ streams print them at precision 17 (`%.17g`), and records are written in the order they
//! were read ([`RecordOrder`]), since COLMAP writes hash-map order, not id order.

mod bin;
mod stats;
mod txt;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::ids::{CameraId, ImageId, Point3DId};

pub use stats::ModelStats;
pub use txt::format_g17;

/// One keypoint of a registered image and the 3D point it observes, if any.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point2D {
    /// Pixels, top-left pixel centre at (0.5, 0.5).
    pub xy: Vector2<f64>,
    pub point3d_id: Option<Point3DId>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub id: ImageId,
    pub camera_id: CameraId,
    pub name: String,
    /// World to camera; the quaternion is kept exactly as read so files round-trip bit for bit.
    pub cam_from_world: Isometry3<f64>,
    pub points2d: Vec<Point2D>,
}

impl Image {
    /// Number of keypoints that observe a 3D point.
    pub fn num_observations(&self) -> usize {
        self.points2d
            .iter()
            .filter(|p| p.point3d_id.is_some())
            .count()
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Point3D {
    pub xyz: Vector3<f64>,
    pub rgb: [u8; 3],
    /// COLMAP's stored mean reprojection error over the track, pixels (−1 if unknown).
    pub error: f64,
    /// (image, index into that image's `points2d`).
    pub track: Vec<(ImageId, u32)>,
}

/// The order in which records appeared in the files read; writers emit these ids first (those
/// still present), then any others by increasing id. Empty for models built in memory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordOrder {
    pub cameras: Vec<CameraId>,
    pub images: Vec<ImageId>,
    pub points: Vec<Point3DId>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct SparseModel {
    pub cameras: BTreeMap<CameraId, Camera>,
    /// Registered images.
    pub images: BTreeMap<ImageId, Image>,
    pub points: BTreeMap<Point3DId, Point3D>,
    pub order: RecordOrder,
}

/// Which files a model lives in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelFormat {
    /// `cameras.bin`, `images.bin`, `points3D.bin`.
    Binary,
    /// `cameras.txt`, `images.txt`, `points3D.txt`.
    Text,
}

impl ModelFormat {
    pub fn extension(self) -> &'static str {
        match self {
            ModelFormat::Binary => "bin",
            ModelFormat::Text => "txt",
        }
    }
}

/// A sparse-model error, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct ModelError {
    pub path: PathBuf,
    pub kind: ModelErrorKind,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelErrorKind {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("truncated: needs {needed} more bytes at offset {offset} (file has {len})")]
    Truncated {
        offset: usize,
        needed: usize,
        len: usize,
    },
    #[error("{0} unexpected bytes after the last record")]
    TrailingBytes(usize),
    #[error("line {line}: {what}")]
    Parse { line: usize, what: String },
    #[error("{0}")]
    Invalid(String),
    #[error("no cameras.bin or cameras.txt in this directory")]
    NoModel,
}

impl ModelError {
    pub(crate) fn new(path: &Path, kind: ModelErrorKind) -> Self {
        ModelError {
            path: path.to_path_buf(),
            kind,
        }
    }
}

/// Below this norm a quaternion names no rotation: normalizing it would divide by (nearly) zero,
/// and Ceres' quaternion manifold aborts the process on the NaN that follows.
pub const MIN_QUATERNION_NORM: f64 = 1e-12;

/// A quaternion whose norm is this close to 1 is kept bit for bit (every file COLMAP or glomesh
/// writes: their quaternions are unit to rounding), so models still round-trip byte for byte;
/// any other is normalized, as COLMAP's readers do (`NormalizeQvec`), since nalgebra's
/// `UnitQuaternion` assumes a unit norm and would otherwise scale points by |q|².
const UNIT_NORM_TOLERANCE: f64 = 1e-12;

/// `(a, b, c)` with Rust's float formatting, for messages.
fn tuple(values: &[f64]) -> String {
    let parts: Vec<String> = values.iter().map(|v| v.to_string()).collect();
    format!("({})", parts.join(", "))
}

/// Checks a pose as read (COLMAP's qvec w, x, y, z and tvec) and builds `cam_from_world`;
/// the error says what is wrong without the element's name (the readers add it).
pub(crate) fn checked_pose(qvec: [f64; 4], tvec: [f64; 3]) -> Result<Isometry3<f64>, String> {
    let norm = qvec.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(qvec.iter().all(|v| v.is_finite()) && norm > MIN_QUATERNION_NORM) {
        return Err(format!("quaternion {} is not a rotation", tuple(&qvec)));
    }
    if !tvec.iter().all(|v| v.is_finite()) {
        return Err(format!("translation {} is not finite", tuple(&tvec)));
    }
    let qvec = if (norm - 1.0).abs() <= UNIT_NORM_TOLERANCE {
        qvec
    } else {
        qvec.map(|v| v / norm)
    };
    Ok(crate::geometry::pose_from_qvec_tvec(qvec, tvec))
}

/// Checks a camera as read (see [`Camera::check`]); the error names the camera.
pub(crate) fn checked_camera(camera: Camera) -> Result<Camera, String> {
    match camera.check() {
        Ok(()) => Ok(camera),
        Err(e) => Err(format!("camera {}: {e}", camera.id)),
    }
}

/// Checks a point's position as read; the error names the point.
pub(crate) fn check_point(id: Point3DId, xyz: &Vector3<f64>) -> Result<(), String> {
    if xyz.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(format!(
            "point {id}: position {} is not finite",
            tuple(xyz.as_slice())
        ))
    }
}

fn file_names(format: ModelFormat) -> [String; 3] {
    let ext = format.extension();
    ["cameras", "images", "points3D"].map(|name| format!("{name}.{ext}"))
}

/// Which format the model in `dir` has (binary preferred if both are present).
pub fn detect_format(dir: &Path) -> Result<ModelFormat, ModelError> {
    if !dir.is_dir() {
        let (kind, what) = if dir.exists() {
            (
                std::io::ErrorKind::NotADirectory,
                "is a file, expected a sparse model directory",
            )
        } else {
            (std::io::ErrorKind::NotFound, "no such directory")
        };
        return Err(ModelError::new(
            dir,
            ModelErrorKind::Io(std::io::Error::new(kind, what)),
        ));
    }
    let formats = [ModelFormat::Binary, ModelFormat::Text];
    if let Some(format) = formats
        .into_iter()
        .find(|format| dir.join(&file_names(*format)[0]).is_file())
    {
        return Ok(format);
    }
    // A cameras file that is there but no file (a directory, a device, a symlink loop) is
    // named, rather than said to be missing.
    for format in formats {
        let cameras = dir.join(&file_names(format)[0]);
        if std::fs::symlink_metadata(&cameras).is_ok() {
            let problem = std::fs::metadata(&cameras)
                .and_then(|_| super::check_input_file(&cameras))
                .err();
            if let Some(e) = problem {
                return Err(ModelError::new(&cameras, e.into()));
            }
        }
    }
    Err(ModelError::new(dir, ModelErrorKind::NoModel))
}

fn read_file(path: &Path) -> Result<Vec<u8>, ModelError> {
    super::read_input(path).map_err(|e| ModelError::new(path, e.into()))
}

/// Reads the model in `dir` (binary or text, detected) and checks that it is consistent.
pub fn read_model(dir: impl AsRef<Path>) -> Result<SparseModel, ModelError> {
    let dir = dir.as_ref();
    read_model_as(dir, detect_format(dir)?)
}

/// Reads the model in `dir` in the given format and checks that it is consistent.
pub fn read_model_as(dir: &Path, format: ModelFormat) -> Result<SparseModel, ModelError> {
    let paths = file_names(format).map(|n| dir.join(n));
    let cameras = read_file(&paths[0])?;
    let images = read_file(&paths[1])?;
    let points = read_file(&paths[2])?;
    parse_model_files(format, &paths, [&cameras, &images, &points])
}

/// Parses a model from the bytes of its three files (cameras, images, points3D) and checks it
/// as [`read_model`] does; errors name the files as `cameras.bin` etc. (for fuzzing and
/// in-memory models).
pub fn parse_model(format: ModelFormat, files: [&[u8]; 3]) -> Result<SparseModel, ModelError> {
    let paths = file_names(format).map(PathBuf::from);
    parse_model_files(format, &paths, files)
}

fn parse_model_files(
    format: ModelFormat,
    [cameras_path, images_path, points_path]: &[PathBuf; 3],
    [cameras, images, points]: [&[u8]; 3],
) -> Result<SparseModel, ModelError> {
    let mut model = SparseModel::default();
    match format {
        ModelFormat::Binary => {
            bin::read_cameras(cameras_path, cameras, &mut model)?;
            bin::read_images(images_path, images, &mut model)?;
            bin::read_points(points_path, points, &mut model)?;
        }
        ModelFormat::Text => {
            txt::read_cameras(cameras_path, cameras, &mut model)?;
            txt::read_images(images_path, images, &mut model)?;
            txt::read_points(points_path, points, &mut model)?;
        }
    }
    validate(&model, images_path, points_path)?;
    Ok(model)
}

/// Checks the cross-references that statistics and projections rely on.
fn validate(model: &SparseModel, images_path: &Path, points_path: &Path) -> Result<(), ModelError> {
    let invalid = |path: &Path, what: String| ModelError::new(path, ModelErrorKind::Invalid(what));
    for image in model.images.values() {
        // An observation's pixel is a residual's target in bundle adjustment; a NaN there makes
        // every solve fail. Keypoints that observe nothing are never used, so they may be
        // anything.
        if let Some((k, p)) =
            image.points2d.iter().enumerate().find(|(_, p)| {
                p.point3d_id.is_some() && !(p.xy.x.is_finite() && p.xy.y.is_finite())
            })
        {
            return Err(invalid(
                images_path,
                format!(
                    "image {} (name {}): keypoint {k} at {} observes a point but is not finite",
                    image.id,
                    image.name,
                    tuple(p.xy.as_slice())
                ),
            ));
        }
        if !model.cameras.contains_key(&image.camera_id) {
            return Err(invalid(
                images_path,
                format!(
                    "image {} uses camera {}, which is not in the model",
                    image.id, image.camera_id
                ),
            ));
        }
        for p in &image.points2d {
            if let Some(id) = p.point3d_id {
                if !model.points.contains_key(&id) {
                    return Err(invalid(
                        images_path,
                        format!(
                            "image {} observes point {id}, which is not in the model",
                            image.id
                        ),
                    ));
                }
            }
        }
    }
    for (id, point) in &model.points {
        for &(image_id, idx) in &point.track {
            let ok = model
                .images
                .get(&image_id)
                .and_then(|image| image.points2d.get(idx as usize))
                .is_some_and(|p| p.point3d_id == Some(*id));
            if !ok {
                return Err(invalid(
                    points_path,
                    format!(
                        "point {id}: track element ({image_id}, {idx}) is not an observation of it"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Ids in file order first, then the rest ascending.
fn ordered<K: Ord + Copy, V>(map: &BTreeMap<K, V>, order: &[K]) -> Vec<K> {
    let mut seen = std::collections::BTreeSet::new();
    let mut ids: Vec<K> = order
        .iter()
        .filter(|id| map.contains_key(id) && seen.insert(**id))
        .copied()
        .collect();
    ids.extend(map.keys().filter(|id| !seen.contains(id)).copied());
    ids
}

/// Writes the model into `dir` (created if missing), each file atomically.
pub fn write_model(
    dir: impl AsRef<Path>,
    model: &SparseModel,
    format: ModelFormat,
) -> Result<(), ModelError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|e| ModelError::new(dir, e.into()))?;
    let [cameras_path, images_path, points_path] = file_names(format).map(|n| dir.join(n));
    let (cameras, images, points) = match format {
        ModelFormat::Binary => (
            bin::write_cameras(model),
            bin::write_images(model),
            bin::write_points(model),
        ),
        ModelFormat::Text => (
            txt::write_cameras(model),
            txt::write_images(model),
            txt::write_points(model),
        ),
    };
    for (path, bytes) in [
        (cameras_path, cameras),
        (images_path, images),
        (points_path, points),
    ] {
        super::write_atomic(&path, &bytes).map_err(|e| ModelError::new(&path, e.into()))?;
    }
    Ok(())
}

impl SparseModel {
    /// Observations counted from the images' side (as COLMAP's `ComputeNumObservations`).
    pub fn num_observations(&self) -> usize {
        self.images.values().map(Image::num_observations).sum()
    }

    /// COLMAP's `ComputeMeanTrackLength`: observations / points (0 without points).
    pub fn mean_track_length(&self) -> f64 {
        if self.points.is_empty() {
            0.0
        } else {
            self.num_observations() as f64 / self.points.len() as f64
        }
    }

    /// Every registered image's name and `cam_from_world`, in id order (what pose comparisons
    /// match by name).
    pub fn named_poses(&self) -> Vec<(String, Isometry3<f64>)> {
        self.images
            .values()
            .map(|image| (image.name.clone(), image.cam_from_world))
            .collect()
    }

    /// COLMAP's `ComputeMeanObservationsPerRegImage` (0 without images).
    pub fn mean_observations_per_image(&self) -> f64 {
        if self.images.is_empty() {
            0.0
        } else {
            self.num_observations() as f64 / self.images.len() as f64
        }
    }

    pub fn stats(&self) -> ModelStats {
        stats::compute(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checked_pose_refuses_nan_zero_and_non_finite_translation() {
        let err = checked_pose([f64::NAN, 0.0, 0.0, 0.0], [0.0; 3]).unwrap_err();
        assert_eq!(err, "quaternion (NaN, 0, 0, 0) is not a rotation");
        let err = checked_pose([0.0; 4], [0.0; 3]).unwrap_err();
        assert_eq!(err, "quaternion (0, 0, 0, 0) is not a rotation");
        assert!(checked_pose([1e-13, 0.0, 0.0, 0.0], [0.0; 3]).is_err());
        let err = checked_pose([1.0, 0.0, 0.0, 0.0], [1.0, f64::INFINITY, 0.0]).unwrap_err();
        assert_eq!(err, "translation (1, inf, 0) is not finite");
    }

    #[test]
    fn checked_pose_normalizes_only_what_is_not_unit_already() {
        // Unit to rounding: kept bit for bit (files round-trip).
        let q = [0.5, -0.5, 0.5, 0.5 + 1e-16];
        let pose = checked_pose(q, [1.0, 2.0, 3.0]).unwrap();
        assert_eq!(crate::geometry::qvec(&pose), q);
        // A scaled quaternion becomes the rotation it names.
        let pose = checked_pose([2.0, 0.0, 0.0, 2.0], [0.0; 3]).unwrap();
        let [w, x, y, z] = crate::geometry::qvec(&pose);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((w - h).abs() < 1e-15 && x == 0.0 && y == 0.0 && (z - h).abs() < 1e-15);
        let p = pose * nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!(
            (p.coords - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-15,
            "{p}"
        );
    }

    #[test]
    fn checked_camera_and_point_name_the_element() {
        let camera = Camera::new(
            CameraId(4),
            crate::camera::CameraModel::SimplePinhole,
            0,
            0,
            vec![100.0, 0.0, 0.0],
        )
        .unwrap();
        let err = checked_camera(camera).unwrap_err();
        assert_eq!(err, "camera 4: size 0x0: width and height must be > 0");
        let err = check_point(Point3DId(9), &Vector3::new(1.0, f64::NAN, 2.0)).unwrap_err();
        assert_eq!(err, "point 9: position (1, NaN, 2) is not finite");
        assert!(check_point(Point3DId(9), &Vector3::zeros()).is_ok());
    }

    #[test]
    fn ordered_puts_file_order_first_then_ascending() {
        let map: BTreeMap<u32, ()> = [1, 2, 3, 4].into_iter().map(|k| (k, ())).collect();
        assert_eq!(ordered(&map, &[3, 9, 1, 3]), vec![3, 1, 2, 4]);
    }
}
