//! COLMAP camera models: parameters, projection and unprojection, distortion and its inverse.
//!
//! Frames: `cam` is the camera frame (x right, y down, z forward); `normalized` is the image plane
//! at z = 1 before distortion; `image` is pixels with the top-left pixel's centre at (0.5, 0.5)
//! (COLMAP's convention, SPEC §0). Formulas follow COLMAP 3.8 `src/base/camera_models.h`.

use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::ids::CameraId;

/// The COLMAP camera models glomesh reads and writes, with COLMAP's numeric ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CameraModel {
    /// f, cx, cy.
    SimplePinhole,
    /// fx, fy, cx, cy.
    Pinhole,
    /// f, cx, cy, k.
    SimpleRadial,
    /// f, cx, cy, k1, k2.
    Radial,
    /// fx, fy, cx, cy, k1, k2, p1, p2.
    OpenCv,
}

/// A camera model id or name that glomesh does not know, or parameters that do not fit the model.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("unknown camera model id {0} (known: 0 SIMPLE_PINHOLE, 1 PINHOLE, 2 SIMPLE_RADIAL, 3 RADIAL, 4 OPENCV)")]
    UnknownModelId(i64),
    #[error("unknown camera model name {0:?} (known: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV)")]
    UnknownModelName(String),
    #[error("camera model {model} takes {expected} parameters, got {got}")]
    ParamCount {
        model: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("size {width}x{height}: width and height must be > 0")]
    EmptySize { width: u64, height: u64 },
    #[error("parameter {name} is {value} (not finite)")]
    NonFiniteParam { name: &'static str, value: f64 },
    #[error("focal length {name} is {value}, must be > 0")]
    Focal { name: &'static str, value: f64 },
}

impl CameraModel {
    /// All models, in id order.
    pub const ALL: [CameraModel; 5] = [
        CameraModel::SimplePinhole,
        CameraModel::Pinhole,
        CameraModel::SimpleRadial,
        CameraModel::Radial,
        CameraModel::OpenCv,
    ];

    /// COLMAP's model id (`cameras.model` in the database, `model_id` in `cameras.bin`).
    pub fn id(self) -> i32 {
        match self {
            CameraModel::SimplePinhole => 0,
            CameraModel::Pinhole => 1,
            CameraModel::SimpleRadial => 2,
            CameraModel::Radial => 3,
            CameraModel::OpenCv => 4,
        }
    }

    pub fn from_id(id: i64) -> Result<Self, CameraError> {
        Self::ALL
            .into_iter()
            .find(|m| i64::from(m.id()) == id)
            .ok_or(CameraError::UnknownModelId(id))
    }

    /// COLMAP's model name (`cameras.txt`).
    pub fn name(self) -> &'static str {
        match self {
            CameraModel::SimplePinhole => "SIMPLE_PINHOLE",
            CameraModel::Pinhole => "PINHOLE",
            CameraModel::SimpleRadial => "SIMPLE_RADIAL",
            CameraModel::Radial => "RADIAL",
            CameraModel::OpenCv => "OPENCV",
        }
    }

    pub fn from_name(name: &str) -> Result<Self, CameraError> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| CameraError::UnknownModelName(name.to_string()))
    }

    pub fn num_params(self) -> usize {
        match self {
            CameraModel::SimplePinhole => 3,
            CameraModel::Pinhole => 4,
            CameraModel::SimpleRadial => 4,
            CameraModel::Radial => 5,
            CameraModel::OpenCv => 8,
        }
    }

    /// Number of leading focal-length parameters (1 or 2); principal point follows them.
    pub fn num_focal_params(self) -> usize {
        match self {
            CameraModel::Pinhole | CameraModel::OpenCv => 2,
            _ => 1,
        }
    }

    /// Indices of the distortion parameters in the parameter vector (empty for pinhole models).
    pub fn extra_param_range(self) -> std::ops::Range<usize> {
        let start = self.num_focal_params() + 2;
        start..self.num_params()
    }

    pub fn has_distortion(self) -> bool {
        !self.extra_param_range().is_empty()
    }

    /// COLMAP's parameter names in order (`CameraModel::params_info`), for error messages.
    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            CameraModel::SimplePinhole => &["f", "cx", "cy"],
            CameraModel::Pinhole => &["fx", "fy", "cx", "cy"],
            CameraModel::SimpleRadial => &["f", "cx", "cy", "k"],
            CameraModel::Radial => &["f", "cx", "cy", "k1", "k2"],
            CameraModel::OpenCv => &["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"],
        }
    }

    /// COLMAP's default parameters for an image of `width`×`height` pixels and focal `focal` px:
    /// principal point at the image centre, zero distortion.
    pub fn default_params(self, focal: f64, width: u64, height: u64) -> Vec<f64> {
        let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
        let mut params = vec![focal; self.num_focal_params()];
        params.extend([cx, cy]);
        params.resize(self.num_params(), 0.0);
        params
    }
}

/// One camera's intrinsics, as COLMAP stores them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub id: CameraId,
    pub model: CameraModel,
    pub width: u64,
    pub height: u64,
    /// Parameters in the model's order (see [`CameraModel`]).
    pub params: Vec<f64>,
}

/// Newton iterations for inverting the distortion; COLMAP uses 100 with a 1e-10 step tolerance.
const UNDISTORT_MAX_ITERATIONS: usize = 100;
const UNDISTORT_STEP_TOLERANCE: f64 = 1e-10;

impl Camera {
    /// A camera after checking that the parameter count fits the model.
    pub fn new(
        id: CameraId,
        model: CameraModel,
        width: u64,
        height: u64,
        params: Vec<f64>,
    ) -> Result<Self, CameraError> {
        if params.len() != model.num_params() {
            return Err(CameraError::ParamCount {
                model: model.name(),
                expected: model.num_params(),
                got: params.len(),
            });
        }
        Ok(Camera {
            id,
            model,
            width,
            height,
            params,
        })
    }

    /// Checks what every projection relies on: a non-empty image, finite parameters and
    /// positive focal lengths. [`Camera::new`] does not, since tests and writers build cameras
    /// freely; the readers of files (sparse models, databases) call this so that a 0×0 or NaN
    /// camera is refused at the file boundary instead of turning into NaN poses, divisions by
    /// zero or a Ceres abort far downstream.
    pub fn check(&self) -> Result<(), CameraError> {
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::EmptySize {
                width: self.width,
                height: self.height,
            });
        }
        let names = self.model.param_names();
        for (i, &value) in self.params.iter().enumerate() {
            let name = names.get(i).copied().unwrap_or("?");
            if !value.is_finite() {
                return Err(CameraError::NonFiniteParam { name, value });
            }
            if i < self.model.num_focal_params() && value <= 0.0 {
                return Err(CameraError::Focal { name, value });
            }
        }
        Ok(())
    }

    /// Focal lengths (fx, fy) in pixels.
    pub fn focal(&self) -> (f64, f64) {
        match self.model.num_focal_params() {
            1 => (self.params[0], self.params[0]),
            _ => (self.params[0], self.params[1]),
        }
    }

    /// Mean focal length in pixels (the scale for pixel thresholds in normalized coordinates).
    pub fn mean_focal(&self) -> f64 {
        let (fx, fy) = self.focal();
        0.5 * (fx + fy)
    }

    /// Principal point (cx, cy) in pixels.
    pub fn principal_point(&self) -> (f64, f64) {
        let k = self.model.num_focal_params();
        (self.params[k], self.params[k + 1])
    }

    fn extra(&self) -> &[f64] {
        &self.params[self.model.extra_param_range()]
    }

    /// The distortion offset (du, dv) that COLMAP adds to undistorted normalized coordinates.
    pub fn distortion(&self, normalized: Vector2<f64>) -> Vector2<f64> {
        let (u, v) = (normalized.x, normalized.y);
        let extra = self.extra();
        let (u2, v2, uv) = (u * u, v * v, u * v);
        let r2 = u2 + v2;
        match self.model {
            CameraModel::SimplePinhole | CameraModel::Pinhole => Vector2::zeros(),
            CameraModel::SimpleRadial => {
                let radial = extra[0] * r2;
                Vector2::new(u * radial, v * radial)
            }
            CameraModel::Radial => {
                let radial = extra[0] * r2 + extra[1] * r2 * r2;
                Vector2::new(u * radial, v * radial)
            }
            CameraModel::OpenCv => {
                let (k1, k2, p1, p2) = (extra[0], extra[1], extra[2], extra[3]);
                let radial = k1 * r2 + k2 * r2 * r2;
                Vector2::new(
                    u * radial + 2.0 * p1 * uv + p2 * (r2 + 2.0 * u2),
                    v * radial + 2.0 * p2 * uv + p1 * (r2 + 2.0 * v2),
                )
            }
        }
    }

    /// Undistorted normalized coordinates → distorted normalized coordinates.
    pub fn distort(&self, undistorted: Vector2<f64>) -> Vector2<f64> {
        undistorted + self.distortion(undistorted)
    }

    /// Distorted normalized coordinates → undistorted, by Newton's method on `distort(x) = target`
    /// with an analytic-free central-difference Jacobian (as COLMAP's `IterativeUndistortion`).
    pub fn undistort(&self, distorted: Vector2<f64>) -> Vector2<f64> {
        if !self.model.has_distortion() {
            return distorted;
        }
        let mut x = distorted;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let eps_u = f64::EPSILON.max(x.x.abs() * 1e-6);
            let eps_v = f64::EPSILON.max(x.y.abs() * 1e-6);
            let residual = self.distort(x) - distorted;
            let du = (self.distort(x + Vector2::new(eps_u, 0.0))
                - self.distort(x - Vector2::new(eps_u, 0.0)))
                / (2.0 * eps_u);
            let dv = (self.distort(x + Vector2::new(0.0, eps_v))
                - self.distort(x - Vector2::new(0.0, eps_v)))
                / (2.0 * eps_v);
            let jacobian = Matrix2::from_columns(&[du, dv]);
            let Some(inverse) = jacobian.try_inverse() else {
                break;
            };
            let step = inverse * residual;
            x -= step;
            if step.norm_squared() < UNDISTORT_STEP_TOLERANCE * UNDISTORT_STEP_TOLERANCE {
                break;
            }
        }
        x
    }

    /// Normalized (undistorted) image-plane point → pixel coordinates.
    pub fn normalized_to_image(&self, normalized: Vector2<f64>) -> Vector2<f64> {
        let distorted = self.distort(normalized);
        let (fx, fy) = self.focal();
        let (cx, cy) = self.principal_point();
        Vector2::new(fx * distorted.x + cx, fy * distorted.y + cy)
    }

    /// Pixel coordinates → normalized (undistorted) image-plane point.
    pub fn image_to_normalized(&self, image: Vector2<f64>) -> Vector2<f64> {
        let (fx, fy) = self.focal();
        let (cx, cy) = self.principal_point();
        self.undistort(Vector2::new((image.x - cx) / fx, (image.y - cy) / fy))
    }

    /// A point in the camera frame → pixel coordinates; `None` at or behind the camera centre.
    pub fn project(&self, point_cam: Vector3<f64>) -> Option<Vector2<f64>> {
        (point_cam.z > f64::EPSILON).then(|| {
            self.normalized_to_image(Vector2::new(
                point_cam.x / point_cam.z,
                point_cam.y / point_cam.z,
            ))
        })
    }

    /// Pixel coordinates → unit bearing in the camera frame.
    pub fn unproject(&self, image: Vector2<f64>) -> Vector3<f64> {
        self.image_to_normalized(image).push(1.0).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cameras() -> Vec<Camera> {
        let id = CameraId(1);
        [
            (CameraModel::SimplePinhole, vec![500.0, 320.0, 240.0]),
            (CameraModel::Pinhole, vec![510.0, 490.0, 321.0, 239.0]),
            (CameraModel::SimpleRadial, vec![500.0, 320.0, 240.0, -0.08]),
            (CameraModel::Radial, vec![500.0, 320.0, 240.0, -0.1, 0.02]),
            (
                CameraModel::OpenCv,
                vec![510.0, 490.0, 321.0, 239.0, -0.1, 0.02, 0.001, -0.002],
            ),
        ]
        .into_iter()
        .map(|(model, params)| Camera::new(id, model, 640, 480, params).unwrap())
        .collect()
    }

    #[test]
    fn ids_and_names_round_trip() {
        for model in CameraModel::ALL {
            assert_eq!(CameraModel::from_id(model.id().into()), Ok(model));
            assert_eq!(CameraModel::from_name(model.name()), Ok(model));
            assert_eq!(
                model.default_params(100.0, 10, 20).len(),
                model.num_params()
            );
        }
        assert_eq!(
            CameraModel::from_id(11),
            Err(CameraError::UnknownModelId(11))
        );
        assert!(CameraModel::from_name("FISHEYE").is_err());
    }

    #[test]
    fn wrong_param_count_is_an_error() {
        let err = Camera::new(CameraId(1), CameraModel::Radial, 10, 10, vec![1.0; 4]).unwrap_err();
        assert!(err.to_string().contains("takes 5 parameters, got 4"));
    }

    #[test]
    fn undistort_inverts_distort_across_the_image() {
        for camera in cameras() {
            for i in 0..=10 {
                for j in 0..=10 {
                    let pixel = Vector2::new(64.0 * i as f64, 48.0 * j as f64);
                    let normalized = camera.image_to_normalized(pixel);
                    let back = camera.normalized_to_image(normalized);
                    assert!(
                        (back - pixel).norm() < 1e-8,
                        "{:?}: {pixel} -> {back}",
                        camera.model
                    );
                }
            }
        }
    }

    #[test]
    fn project_then_unproject_gives_the_bearing() {
        for camera in cameras() {
            let point = Vector3::new(0.3, -0.2, 2.0);
            let pixel = camera.project(point).unwrap();
            let bearing = camera.unproject(pixel);
            assert!((bearing - point.normalize()).norm() < 1e-10);
            assert!(camera.project(Vector3::new(0.0, 0.0, -1.0)).is_none());
        }
    }

    #[test]
    fn distortion_matches_colmap_formula_by_hand() {
        // OPENCV at (u, v) = (0.1, -0.2): r2 = 0.05, radial = k1 r2 + k2 r2^2.
        let camera = &cameras()[4];
        let (u, v, r2) = (0.1, -0.2, 0.05_f64);
        let radial = -0.1 * r2 + 0.02 * r2 * r2;
        let du = u * radial + 2.0 * 0.001 * u * v + -0.002 * (r2 + 2.0 * u * u);
        let dv = v * radial + 2.0 * -0.002 * u * v + 0.001 * (r2 + 2.0 * v * v);
        let d = camera.distortion(Vector2::new(u, v));
        assert!((d.x - du).abs() < 1e-15 && (d.y - dv).abs() < 1e-15);
        let pixel = camera.normalized_to_image(Vector2::new(u, v));
        assert!((pixel.x - (510.0 * (u + du) + 321.0)).abs() < 1e-12);
        assert!((pixel.y - (490.0 * (v + dv) + 239.0)).abs() < 1e-12);
    }

    #[test]
    fn check_refuses_empty_size_non_finite_params_and_non_positive_focal() {
        for camera in cameras() {
            assert_eq!(camera.check(), Ok(()));
            assert_eq!(camera.model.param_names().len(), camera.model.num_params());
        }
        let good = &cameras()[1];
        let with = |f: &dyn Fn(&mut Camera)| {
            let mut c = good.clone();
            f(&mut c);
            c.check().unwrap_err().to_string()
        };
        assert_eq!(
            with(&|c| c.width = 0),
            "size 0x480: width and height must be > 0"
        );
        assert!(with(&|c| c.height = 0).contains("640x0"));
        assert_eq!(
            with(&|c| c.params[1] = 0.0),
            "focal length fy is 0, must be > 0"
        );
        assert!(with(&|c| c.params[0] = -5.0).contains("fx is -5"));
        assert_eq!(
            with(&|c| c.params[0] = f64::NAN),
            "parameter fx is NaN (not finite)"
        );
        assert!(with(&|c| c.params[3] = f64::INFINITY).contains("cy is inf"));
        let mut distorted = cameras()[4].clone();
        distorted.params[7] = f64::NAN;
        assert!(distorted.check().unwrap_err().to_string().contains("p2"));
    }
}
