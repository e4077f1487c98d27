//! Per-pixel front-to-back compositing: which Gaussians contribute, and the composited outputs.

use nalgebra::Vector2;

use super::project::Projected;
use super::{RenderOptions, RenderOutput};

/// Centre of pixel (column `i`, row `j`) in COLMAP's convention.
pub fn pixel_centre(i: usize, j: usize) -> Vector2<f64> {
    Vector2::new(i as f64 + 0.5, j as f64 + 0.5)
}

/// One Gaussian's contribution to one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contribution {
    /// Position in the depth-sorted projected list.
    pub slot: usize,
    /// `exp(−½ dᵀ Σ2D⁻¹ d)`, `d = pixel − mean2d`.
    pub gauss: f64,
    /// `min(alpha_max, opacity·gauss)`.
    pub alpha: f64,
    /// True when `alpha` was clamped to `alpha_max` (then it has no gradient).
    pub clamped: bool,
    /// Transmittance before this Gaussian, `Tᵢ = Πⱼ<ᵢ (1 − αⱼ)`.
    pub transmittance: f64,
}

/// Contributions to the pixel at `pixel`, front to back, and the final transmittance.
///
/// For each Gaussian in depth order, with `m² = dᵀ Σ2D⁻¹ d`:
/// 1. skip when `m² > max_mahalanobis_sq` (outside the 3σ ellipse);
/// 2. `α = min(alpha_max, opacity·exp(−½ m²))`; skip when `α < alpha_min`;
/// 3. `T_next = T·(1 − α)`; when `T_next < transmittance_min`, stop *without* adding this
///    Gaussian (the 3DGS rule: the next transmittance is tested before compositing);
/// 4. otherwise composite with weight `α·T` and set `T = T_next`.
pub fn pixel_contributions(
    projected: &[Projected],
    pixel: Vector2<f64>,
    options: &RenderOptions,
) -> (Vec<Contribution>, f64) {
    let mut t = 1.0;
    let mut out = Vec::new();
    for (slot, p) in projected.iter().enumerate() {
        let d = pixel - p.mean2d;
        let m2 = d.dot(&(p.conic * d));
        let inside = m2 <= options.max_mahalanobis_sq; // false for NaN too
        if !inside {
            continue;
        }
        let gauss = (-0.5 * m2).exp();
        let raw = p.opacity * gauss;
        let clamped = raw > options.alpha_max;
        let alpha = if clamped { options.alpha_max } else { raw };
        if alpha < options.alpha_min {
            continue;
        }
        let t_next = t * (1.0 - alpha);
        if t_next < options.transmittance_min {
            break;
        }
        out.push(Contribution {
            slot,
            gauss,
            alpha,
            clamped,
            transmittance: t,
        });
        t = t_next;
    }
    (out, t)
}

/// Composited values of one pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelOutput {
    pub rgb: [f64; 3],
    pub alpha: f64,
    pub expected_depth: f64,
    pub median_depth: f64,
    pub normal: [f64; 3],
    /// Index into the contributions of the Gaussian whose depth is the median, if any.
    pub median_contribution: Option<usize>,
}

/// Composites `contributions` (from [`pixel_contributions`]).
pub fn composite(
    projected: &[Projected],
    contributions: &(Vec<Contribution>, f64),
    options: &RenderOptions,
) -> PixelOutput {
    let (list, t_final) = contributions;
    let mut rgb = [0.0; 3];
    let mut normal = [0.0; 3];
    let mut depth_sum = 0.0;
    let mut median_contribution = None;
    for (n, c) in list.iter().enumerate() {
        let p = &projected[c.slot];
        let w = c.alpha * c.transmittance;
        for k in 0..3 {
            rgb[k] += w * p.color[k];
            normal[k] += w * p.normal[k];
        }
        depth_sum += w * p.mean_cam.z;
        // RaDe-GS/MILo: the last Gaussian entered with T > 0.5.
        if c.transmittance > 0.5 {
            median_contribution = Some(n);
        }
    }
    for (k, v) in rgb.iter_mut().enumerate() {
        *v += t_final * options.background[k];
    }
    let alpha = 1.0 - t_final;
    let expected_depth = if list.is_empty() {
        0.0
    } else {
        depth_sum / alpha
    };
    let median_depth = median_contribution.map_or(0.0, |n| projected[list[n].slot].mean_cam.z);
    PixelOutput {
        rgb,
        alpha,
        expected_depth,
        median_depth,
        normal,
        median_contribution,
    }
}

/// Rasterizes depth-sorted projected Gaussians (from [`super::project::project_all`]) into a
/// `width × height` image: the rasterization stage of [`super::render`] on its own.
pub fn rasterize(
    projected: &[Projected],
    width: usize,
    height: usize,
    options: &RenderOptions,
) -> RenderOutput {
    let n = width * height;
    let mut out = RenderOutput {
        width,
        height,
        rgb: vec![[0.0; 3]; n],
        alpha: vec![0.0; n],
        expected_depth: vec![0.0; n],
        median_depth: vec![0.0; n],
        normal: vec![[0.0; 3]; n],
    };
    for j in 0..height {
        for i in 0..width {
            let contributions = pixel_contributions(projected, pixel_centre(i, j), options);
            let p = composite(projected, &contributions, options);
            let idx = j * width + i;
            out.rgb[idx] = p.rgb;
            out.alpha[idx] = p.alpha;
            out.expected_depth[idx] = p.expected_depth;
            out.median_depth[idx] = p.median_depth;
            out.normal[idx] = p.normal;
        }
    }
    out
}
