//! `splat::reference`: an f64 CPU renderer for Gaussian scenes with analytic gradients — the
//! ground truth the GPU kernels are tested against. Plain loops, every Gaussian at every pixel;
//! clarity over speed.
//!
//! # Conventions
//! - Pose `cam_from_world` (`x_cam = R x_world + t`), OpenCV camera axes (x right, y down,
//!   z forward).
//! - Pinhole intrinsics in COLMAP's pixel convention: `u = fx·x/z + cx`, and pixel `(i, j)`
//!   (column `i`, row `j`) is sampled at its centre `(i + 0.5, j + 0.5)`, as gsplat's rasterizer
//!   does. INRIA 3DGS samples at integer coordinates, so to reproduce one of its images here
//!   shift its principal point by +0.5 px (its centred `(W−1)/2` is COLMAP's `W/2`).
//! - Images are row-major, index `j·width + i`.
//!
//! # Forward model (one pixel)
//! 1. [`project`]: each Gaussian is culled or projected to a 2D mean, a 2D covariance
//!    `Σ2D = J W Σ Wᵀ Jᵀ + eps2d·I` (EWA, no FOV clamping of `x/z`), an opacity (optionally times
//!    the anti-aliasing compensation), a colour from SH and a camera-frame normal.
//! 2. [`rasterize`]: the survivors are sorted by camera-frame depth `z` (ties by index) and
//!    composited front to back; the exact rules are in [`rasterize::pixel_contributions`].
//!
//! # Gradients
//! [`render_backward`] takes cotangents of every output image and returns gradients for every
//! scene parameter and for the pose, as the se(3) tangent of a left perturbation
//! `cam_from_world ← exp(ξ)·cam_from_world`, `ξ = [ρ (translation, 3), φ (rotation, 3)]`; to first
//! order a camera-frame point moves by `δx_cam = ρ + φ × x_cam`.
//! Median depth is the depth of one selected Gaussian: the selection is piecewise constant and
//! gets no gradient, the selected Gaussian's depth gets the full median-depth cotangent (the
//! straight-through treatment of RaDe-GS / MILo).

pub mod backward;
pub mod project;
pub mod rasterize;

use nalgebra::Isometry3;

use super::gaussians::{Gaussians, GaussiansError};
use super::sh::SH_COEFFS_MAX;

pub use backward::{rasterize_backward, render_backward};
// The camera and the options are shared with the GPU renderer; they live in `splat::camera`.
pub use super::camera::{Pinhole, RenderOptions};

/// Rendered images, each `width·height` entries, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOutput {
    pub width: usize,
    pub height: usize,
    /// `Σ wᵢ cᵢ + T_final·background`, `wᵢ = αᵢ Tᵢ`.
    pub rgb: Vec<[f64; 3]>,
    /// `Σ wᵢ = 1 − T_final`.
    pub alpha: Vec<f64>,
    /// `Σ wᵢ zᵢ / Σ wᵢ` (camera-frame z of the means); 0 where nothing contributes.
    pub expected_depth: Vec<f64>,
    /// `z` of the first contributing Gaussian after which `T ≤ 0.5`; if `T` never gets there,
    /// that of the last contributing Gaussian (RaDe-GS/MILo rule); 0 where nothing contributes.
    pub median_depth: Vec<f64>,
    /// `Σ wᵢ nᵢ` (not normalized), `nᵢ` the Gaussian's shortest axis in the camera frame,
    /// flipped so that `nᵢ · x_cam ≤ 0` (facing the camera).
    pub normal: Vec<[f64; 3]>,
}

/// Cotangents (upstream gradients) of each output image; same shapes as [`RenderOutput`].
#[derive(Clone, Debug, PartialEq)]
pub struct OutputGrads {
    pub rgb: Vec<[f64; 3]>,
    pub alpha: Vec<f64>,
    pub expected_depth: Vec<f64>,
    pub median_depth: Vec<f64>,
    pub normal: Vec<[f64; 3]>,
}

impl OutputGrads {
    /// All-zero cotangents for a `width × height` image.
    pub fn zeros(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            rgb: vec![[0.0; 3]; n],
            alpha: vec![0.0; n],
            expected_depth: vec![0.0; n],
            median_depth: vec![0.0; n],
            normal: vec![[0.0; 3]; n],
        }
    }
}

/// Gradients of the loss with respect to each scene parameter (same layout as [`Gaussians`]) and
/// the pose. Culled Gaussians get zeros.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneGrads {
    pub means: Vec<nalgebra::Vector3<f64>>,
    pub log_scales: Vec<nalgebra::Vector3<f64>>,
    /// With respect to the stored (unnormalized) quaternion `[w, x, y, z]`.
    pub quats: Vec<[f64; 4]>,
    pub opacity_logits: Vec<f64>,
    /// `sh[i][k][channel]`; zero for coefficients above the degree in use.
    pub sh: Vec<[[f64; 3]; SH_COEFFS_MAX]>,
    /// With respect to the projected 2D mean in pixels (what 3DGS densification accumulates).
    pub means2d: Vec<[f64; 2]>,
    /// se(3) tangent `[ρx, ρy, ρz, φx, φy, φz]` of the left perturbation `exp(ξ)·cam_from_world`.
    pub cam_from_world: [f64; 6],
}

impl SceneGrads {
    /// Zero gradients for `n` Gaussians.
    pub fn zeros(n: usize) -> Self {
        Self {
            means: vec![nalgebra::Vector3::zeros(); n],
            log_scales: vec![nalgebra::Vector3::zeros(); n],
            quats: vec![[0.0; 4]; n],
            opacity_logits: vec![0.0; n],
            sh: vec![[[0.0; 3]; SH_COEFFS_MAX]; n],
            means2d: vec![[0.0; 2]; n],
            cam_from_world: [0.0; 6],
        }
    }
}

/// Bad input to the reference renderer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RenderError {
    #[error("invalid scene: {0}")]
    Scene(#[from] GaussiansError),
    #[error("intrinsics must be finite with fx, fy > 0 (got fx {fx}, fy {fy}, cx {cx}, cy {cy})")]
    Intrinsics { fx: f64, fy: f64, cx: f64, cy: f64 },
    #[error("cam_from_world is not finite")]
    Pose,
    #[error("output gradient `{image}` has {got} entries, the image has {expected}")]
    GradShape {
        image: &'static str,
        got: usize,
        expected: usize,
    },
}

/// The checks every renderer makes of its inputs: a consistent scene, then [`check_camera`].
pub fn check_inputs(
    gaussians: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
) -> Result<(), RenderError> {
    gaussians.check()?;
    check_camera(cam_from_world, camera)
}

/// A finite pose and finite intrinsics with positive focal lengths.
pub fn check_camera(cam_from_world: &Isometry3<f64>, camera: &Pinhole) -> Result<(), RenderError> {
    let pose = cam_from_world.to_homogeneous();
    if !pose.iter().all(|v| v.is_finite()) {
        return Err(RenderError::Pose);
    }
    let Pinhole { fx, fy, cx, cy, .. } = *camera;
    let finite = [fx, fy, cx, cy].iter().all(|v| v.is_finite());
    if !finite || fx <= 0.0 || fy <= 0.0 {
        return Err(RenderError::Intrinsics { fx, fy, cx, cy });
    }
    Ok(())
}

/// Renders the scene from `cam_from_world` (see the module docs for the model).
pub fn render(
    gaussians: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
) -> Result<RenderOutput, RenderError> {
    check_inputs(gaussians, cam_from_world, camera)?;
    let projected = project::project_all(gaussians, cam_from_world, camera, options);
    Ok(rasterize::rasterize(
        &projected,
        camera.width,
        camera.height,
        options,
    ))
}
