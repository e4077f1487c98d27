//! Analytic gradients of [`super::render`]: per-pixel compositing backward (back to front), then
//! per-Gaussian projection backward.

use nalgebra::{Isometry3, Matrix2, Vector3};

use super::project::{project_all, project_backward, PoseGradAccum, Projected, ProjectedGrads};
use super::rasterize::{composite, pixel_centre, pixel_contributions};
use super::{check_inputs, OutputGrads, Pinhole, RenderError, RenderOptions, SceneGrads};
use crate::splat::gaussians::Gaussians;

/// Gradients of `L = Σ_pixels ⟨grads, outputs⟩` with respect to the scene and the pose.
///
/// Compositing backward, per pixel with contributions `i` (weights `wᵢ = αᵢTᵢ`) and outputs
/// `F = Σ wᵢ fᵢ + T_final f_bg`: `∂F/∂αᵢ = Tᵢ fᵢ − (Σ_{j>i} wⱼ fⱼ + T_final f_bg)/(1 − αᵢ)`, applied
/// to the scalar `fᵢ = g_rgb·cᵢ + g_A + g_D zᵢ + g_N·nᵢ` where expected depth `D/A` has been
/// split into its numerator `D = Σ wᵢzᵢ` (cotangent `g_ED/A`) and `A` (cotangent
/// `g_alpha − g_ED·D/A²`). Clamped `α` (at `alpha_max`) passes no gradient; skipped and stopped
/// Gaussians are constants, as in 3DGS.
pub fn render_backward(
    gaussians: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
    grads: &OutputGrads,
) -> Result<SceneGrads, RenderError> {
    check_inputs(gaussians, cam_from_world, camera)?;
    let projected = project_all(gaussians, cam_from_world, camera, options);
    let pgrads = rasterize_backward(&projected, camera.width, camera.height, options, grads)?;
    let mut scene = SceneGrads::zeros(gaussians.len());
    let mut pose = PoseGradAccum::default();
    for (p, pg) in projected.iter().zip(&pgrads) {
        let g = project_backward(gaussians, p, pg, cam_from_world, camera, options, &mut pose);
        let i = p.index;
        scene.means[i] = g.mean;
        scene.log_scales[i] = g.log_scale;
        scene.quats[i] = g.quat;
        scene.opacity_logits[i] = g.opacity_logit;
        scene.sh[i] = g.sh;
        scene.means2d[i] = [pg.mean2d.x, pg.mean2d.y];
    }
    scene.cam_from_world = pose.to_tangent(cam_from_world);
    Ok(scene)
}

/// Gradients with respect to each projected Gaussian's fields (in `projected`'s order): the
/// rasterization stage of [`render_backward`] on its own. `grads` must have `width·height`
/// entries per image (else an error). The conic gradient is full-matrix: a kernel that stores the symmetric
/// conic as `(a, b, c)` gets `∂L/∂b = G₀₁ + G₁₀`.
pub fn rasterize_backward(
    projected: &[Projected],
    width: usize,
    height: usize,
    options: &RenderOptions,
    grads: &OutputGrads,
) -> Result<Vec<ProjectedGrads>, RenderError> {
    check_grad_shapes(grads, width * height)?;
    let mut pgrads = vec![ProjectedGrads::default(); projected.len()];
    for j in 0..height {
        for i in 0..width {
            let idx = j * width + i;
            let pixel = pixel_centre(i, j);
            let contributions = pixel_contributions(projected, pixel, options);
            let out = composite(projected, &contributions, options);
            let (list, t_final) = &contributions;
            if list.is_empty() {
                continue;
            }
            let g_rgb = Vector3::from(grads.rgb[idx]);
            let g_normal = Vector3::from(grads.normal[idx]);
            let alpha = out.alpha;
            let depth_sum = out.expected_depth * alpha;
            let g_depth_sum = grads.expected_depth[idx] / alpha;
            let g_alpha =
                grads.alpha[idx] - grads.expected_depth[idx] * depth_sum / (alpha * alpha);
            let background = Vector3::from(options.background);

            let mut suffix = t_final * g_rgb.dot(&background);
            for c in list.iter().rev() {
                let p = &projected[c.slot];
                let pg = &mut pgrads[c.slot];
                let weight = c.alpha * c.transmittance;
                let color = Vector3::from(p.color);
                let f = g_rgb.dot(&color)
                    + g_alpha
                    + g_depth_sum * p.mean_cam.z
                    + g_normal.dot(&p.normal);
                let g_a = c.transmittance * f - suffix / (1.0 - c.alpha);
                suffix += weight * f;

                for k in 0..3 {
                    pg.color[k] += weight * g_rgb[k];
                }
                pg.normal += weight * g_normal;
                pg.depth += weight * g_depth_sum;
                if c.clamped {
                    continue;
                }
                // α = o·exp(power), power = −½ dᵀ Q d, d = pixel − mean2d.
                pg.opacity += g_a * c.gauss;
                let g_power = g_a * c.alpha;
                let d = pixel - p.mean2d;
                pg.mean2d += (p.conic * d) * g_power;
                pg.conic +=
                    Matrix2::new(d.x * d.x, d.x * d.y, d.y * d.x, d.y * d.y) * (-0.5 * g_power);
            }
            if let Some(n) = out.median_contribution {
                pgrads[list[n].slot].depth += grads.median_depth[idx];
            }
        }
    }

    Ok(pgrads)
}

fn check_grad_shapes(grads: &OutputGrads, n_px: usize) -> Result<(), RenderError> {
    let shapes = [
        ("rgb", grads.rgb.len()),
        ("alpha", grads.alpha.len()),
        ("expected_depth", grads.expected_depth.len()),
        ("median_depth", grads.median_depth.len()),
        ("normal", grads.normal.len()),
    ];
    for (image, got) in shapes {
        if got != n_px {
            return Err(RenderError::GradShape {
                image,
                got,
                expected: n_px,
            });
        }
    }

    Ok(())
}
