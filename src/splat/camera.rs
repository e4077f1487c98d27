//! What every renderer of the project takes, the f64 reference and the GPU one alike: the
//! pinhole camera ([`Pinhole`], COLMAP pixel convention) and the [`RenderOptions`].

/// Pinhole intrinsics (pixels) and image size, COLMAP pixel convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl Pinhole {
    /// The intrinsics of a COLMAP camera that is a pinhole: PINHOLE / SIMPLE_PINHOLE, or any
    /// model whose distortion terms are all zero; `None` otherwise.
    pub fn from_camera(camera: &crate::camera::Camera) -> Option<Self> {
        let extra = &camera.params[camera.model.extra_param_range()];
        if extra.iter().any(|&k| k != 0.0) {
            return None;
        }
        let (fx, fy) = camera.focal();
        let (cx, cy) = camera.principal_point();
        Some(Self {
            fx,
            fy,
            cx,
            cy,
            width: camera.width as usize,
            height: camera.height as usize,
        })
    }
}

/// Rasterization options; the defaults are those of 3DGS / gsplat.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderOptions {
    /// Near plane in camera-frame depth units: Gaussians with mean `z < near` are culled
    /// (gsplat `near_plane` default 0.01).
    pub near: f64,
    /// Isotropic 2D variance added to the projected covariance, px² (3DGS/gsplat `eps2d` 0.3).
    pub eps2d: f64,
    /// gsplat `rasterize_mode="antialiased"`: opacity times
    /// `sqrt(det Σ2D_raw / det(Σ2D_raw + eps2d·I))` (Mip-Splatting compensation). Default off.
    pub antialiased: bool,
    /// Contributions with `α < alpha_min` are skipped (3DGS 1/255).
    pub alpha_min: f64,
    /// `α` is clamped to this value (3DGS 0.99; gsplat uses 0.999).
    pub alpha_max: f64,
    /// Compositing stops before a Gaussian that would bring the transmittance below this
    /// (3DGS 1e-4).
    pub transmittance_min: f64,
    /// A Gaussian contributes only where the squared Mahalanobis distance `dᵀΣ2D⁻¹d` is at most
    /// this (9 = the 3σ ellipse that 3DGS/gsplat tile bounds are built from). It makes the
    /// per-pixel rule exact, so a tiled GPU rasterizer whose tiles cover the 3σ ellipse matches
    /// this reference pixel for pixel.
    pub max_mahalanobis_sq: f64,
    /// Colour behind all Gaussians, linear RGB (default black).
    pub background: [f64; 3],
    /// SH degree used is `min(scene degree, max_sh_degree)` (degree schedules during training).
    pub max_sh_degree: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            near: 0.01,
            eps2d: 0.3,
            antialiased: false,
            alpha_min: 1.0 / 255.0,
            alpha_max: 0.99,
            transmittance_min: 1e-4,
            max_mahalanobis_sq: 9.0,
            background: [0.0; 3],
            max_sh_degree: 3,
        }
    }
}
