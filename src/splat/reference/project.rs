//! Per-Gaussian projection (EWA splatting) and its vector-Jacobian product.
//!
//! Culling rule: a Gaussian is dropped, and contributes to no pixel and no gradient, when any of
//! its parameters in use (mean, log-scale, quaternion, opacity logit, SH up to the degree used)
//! is not finite, its quaternion is zero, its camera-frame depth is `z < near`, or any projected
//! quantity (2D mean, Σ2D, its inverse, opacity, colour) is not finite or Σ2D is not positive
//! definite. So a NaN or an overflow in one Gaussian never reaches another's pixels.

use nalgebra::{Isometry3, Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

use super::{Pinhole, RenderOptions};
use crate::splat::gaussians::{
    normalize_quat, normalize_quat_vjp, quat_to_rotation, quat_to_rotation_vjp, sigmoid, Gaussians,
};
use crate::splat::sh::{basis, basis_gradient, num_coeffs};

/// One Gaussian as the rasterizer sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Projected {
    /// Index into the scene.
    pub index: usize,
    /// Mean in the camera frame; `mean_cam.z` is the sort key and the depth that is composited.
    pub mean_cam: Vector3<f64>,
    /// Projected mean in pixels (COLMAP convention).
    pub mean2d: Vector2<f64>,
    /// `J W Σ Wᵀ Jᵀ` before the `eps2d` blur, px².
    pub cov2d_raw: Matrix2<f64>,
    /// `cov2d_raw + eps2d·I`, px².
    pub cov2d: Matrix2<f64>,
    /// `cov2d⁻¹` (the "conic").
    pub conic: Matrix2<f64>,
    /// `sigmoid(logit)`, times the anti-aliasing compensation when enabled.
    pub opacity: f64,
    /// `max(SH(dir) + 0.5, 0)` per channel, `dir` = unit vector camera centre → mean (world).
    pub color: [f64; 3],
    /// Shortest local axis in the camera frame, sign chosen so that `normal · mean_cam ≤ 0`.
    pub normal: Vector3<f64>,
}

impl Projected {
    /// `m²_max = min(max_mahalanobis_sq, 2 ln(opacity / alpha_min))`: a pixel with
    /// `m² = dᵀΣ2D⁻¹d > m²_max` gets no contribution (the 3σ rule and the α skip together).
    /// Negative (or NaN) when the Gaussian reaches no pixel.
    pub fn contribution_m2_max(&self, options: &RenderOptions) -> f64 {
        let m2_alpha = 2.0 * (self.opacity / options.alpha_min).ln();
        options.max_mahalanobis_sq.min(m2_alpha)
    }

    /// Half-widths (px) of the axis-aligned box around `mean2d` outside which this Gaussian
    /// contributes to no pixel, or `None` when it contributes nowhere. A pixel contributes only
    /// if `m² = dᵀΣ2D⁻¹d ≤ m²_max` with `m²_max = min(max_mahalanobis_sq, 2 ln(opacity /
    /// alpha_min))` (the 3σ rule and the α skip together); that ellipse's bounding box has
    /// half-widths `sqrt(m²_max Σ2D₀₀)`, `sqrt(m²_max Σ2D₁₁)`. Tile lists built from this box
    /// (gsplat's opacity-aware radius, made exact per axis) lose no contribution.
    pub fn bounding_half_extents(&self, options: &RenderOptions) -> Option<Vector2<f64>> {
        let m2_max = self.contribution_m2_max(options);
        let reaches_a_pixel = m2_max >= 0.0;
        if !reaches_a_pixel {
            return None;
        }
        Some(Vector2::new(
            (m2_max * self.cov2d[(0, 0)]).sqrt(),
            (m2_max * self.cov2d[(1, 1)]).sqrt(),
        ))
    }
}

/// Gradients of the loss with respect to the fields of one [`Projected`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProjectedGrads {
    pub mean2d: Vector2<f64>,
    /// Full-matrix gradient (`dL = Σ_ab G_ab dconic_ab`).
    pub conic: Matrix2<f64>,
    pub opacity: f64,
    pub color: [f64; 3],
    pub normal: Vector3<f64>,
    /// With respect to `mean_cam.z` as composited (expected and median depth).
    pub depth: f64,
}

/// SH degree actually used.
pub fn sh_degree_used(gaussians: &Gaussians, options: &RenderOptions) -> usize {
    gaussians.sh_degree.min(options.max_sh_degree).min(3)
}

fn params_finite(g: &Gaussians, i: usize, degree: usize) -> bool {
    g.means[i].iter().all(|v| v.is_finite())
        && g.log_scales[i].iter().all(|v| v.is_finite())
        && g.quats[i].iter().all(|v| v.is_finite())
        && g.opacity_logits[i].is_finite()
        && g.sh[i][..num_coeffs(degree)]
            .iter()
            .flatten()
            .all(|v| v.is_finite())
}

/// Index of the smallest scale (first on ties): the Gaussian's normal axis.
pub fn shortest_axis(log_scale: &Vector3<f64>) -> usize {
    let mut k = 0;
    for a in 1..3 {
        if log_scale[a] < log_scale[k] {
            k = a;
        }
    }
    k
}

/// Jacobian of `(fx x/z + cx, fy y/z + cy)` with respect to `(x, y, z)`.
fn projection_jacobian(p: &Vector3<f64>, camera: &Pinhole) -> Matrix2x3<f64> {
    let (x, y, z) = (p.x, p.y, p.z);
    Matrix2x3::new(
        camera.fx / z,
        0.0,
        -camera.fx * x / (z * z),
        0.0,
        camera.fy / z,
        -camera.fy * y / (z * z),
    )
}

/// Projects Gaussian `i`, or `None` when the culling rule (module docs) drops it.
pub fn project_gaussian(
    g: &Gaussians,
    i: usize,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
) -> Option<Projected> {
    let degree = sh_degree_used(g, options);
    if !params_finite(g, i, degree) {
        return None;
    }
    let q = g.quats[i];
    if q.iter().all(|&v| v == 0.0) {
        return None;
    }
    let w = cam_from_world.rotation.to_rotation_matrix().into_inner();
    let t = cam_from_world.translation.vector;
    let mean_cam = w * g.means[i] + t;
    let in_front = mean_cam.z >= options.near; // false for a NaN depth too
    if !in_front {
        return None;
    }
    let m = quat_to_rotation(&normalize_quat(q));
    let rs = m * Matrix3::from_diagonal(&g.log_scales[i].map(f64::exp));
    let cov_world = rs * rs.transpose();
    let jac = projection_jacobian(&mean_cam, camera);
    let cov2d_raw = jac * w * cov_world * w.transpose() * jac.transpose();
    let cov2d = cov2d_raw + Matrix2::identity() * options.eps2d;
    let det = cov2d.determinant();
    let positive_definite = det > 0.0 && cov2d[(0, 0)] > 0.0; // false for NaN too
    if !positive_definite {
        return None;
    }
    let conic = Matrix2::new(cov2d[(1, 1)], -cov2d[(0, 1)], -cov2d[(1, 0)], cov2d[(0, 0)]) / det;
    let mut opacity = sigmoid(g.opacity_logits[i]);
    if options.antialiased {
        opacity *= (cov2d_raw.determinant().max(0.0) / det).sqrt();
    }
    let mean2d = Vector2::new(
        camera.fx * mean_cam.x / mean_cam.z + camera.cx,
        camera.fy * mean_cam.y / mean_cam.z + camera.cy,
    );
    let color = view_color(g, i, degree, cam_from_world).0;
    let k = shortest_axis(&g.log_scales[i]);
    let axis_cam = w * m.column(k);
    let normal = if axis_cam.dot(&mean_cam) > 0.0 {
        -axis_cam
    } else {
        axis_cam
    };
    let finite = mean2d
        .iter()
        .chain(cov2d.iter())
        .chain(conic.iter())
        .all(|v| v.is_finite())
        && opacity.is_finite()
        && color.iter().all(|v| v.is_finite())
        && normal.iter().all(|v| v.is_finite());
    finite.then_some(Projected {
        index: i,
        mean_cam,
        mean2d,
        cov2d_raw,
        cov2d,
        conic,
        opacity,
        color,
        normal,
    })
}

/// Colour of Gaussian `i` seen from the camera, and the unit view direction (world).
fn view_color(
    g: &Gaussians,
    i: usize,
    degree: usize,
    cam_from_world: &Isometry3<f64>,
) -> ([f64; 3], Vector3<f64>) {
    let centre = cam_from_world.inverse().translation.vector;
    let dir = (g.means[i] - centre).normalize();
    let b = basis(degree, &dir);
    let mut color = [0.0; 3];
    for (c, out) in color.iter_mut().enumerate() {
        let raw: f64 = (0..num_coeffs(degree))
            .map(|k| g.sh[i][k][c] * b[k])
            .sum::<f64>()
            + 0.5;
        *out = raw.max(0.0);
    }
    (color, dir)
}

/// Projects and culls every Gaussian, then sorts the survivors front to back by `mean_cam.z`
/// (ties by scene index).
pub fn project_all(
    g: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
) -> Vec<Projected> {
    let mut out: Vec<Projected> = (0..g.len())
        .filter_map(|i| project_gaussian(g, i, cam_from_world, camera, options))
        .collect();
    out.sort_by(|a, b| {
        a.mean_cam
            .z
            .total_cmp(&b.mean_cam.z)
            .then(a.index.cmp(&b.index))
    });
    out
}

/// Pose gradient accumulators in matrix form: `dL/dR` (entries of the rotation of
/// `cam_from_world`) and `dL/dt`.
#[derive(Clone, Debug, Default)]
pub struct PoseGradAccum {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl PoseGradAccum {
    /// Converts to the se(3) tangent of the left perturbation `exp(ξ)·T`, `ξ = [ρ, φ]`:
    /// `R ← (I + [φ]×) R`, `t ← (I + [φ]×) t + ρ`, so `dL/dρ = dL/dt` and
    /// `dL/dφ = vee(G_R Rᵀ − (G_R Rᵀ)ᵀ) + t × dL/dt`.
    pub fn to_tangent(&self, cam_from_world: &Isometry3<f64>) -> [f64; 6] {
        let r = cam_from_world.rotation.to_rotation_matrix().into_inner();
        let t = cam_from_world.translation.vector;
        let b = self.rotation * r.transpose();
        let phi = Vector3::new(
            b[(2, 1)] - b[(1, 2)],
            b[(0, 2)] - b[(2, 0)],
            b[(1, 0)] - b[(0, 1)],
        ) + t.cross(&self.translation);
        let rho = self.translation;
        [rho.x, rho.y, rho.z, phi.x, phi.y, phi.z]
    }
}

/// Scene-parameter gradients of one Gaussian.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GaussianGrads {
    pub mean: Vector3<f64>,
    pub log_scale: Vector3<f64>,
    pub quat: [f64; 4],
    pub opacity_logit: f64,
    pub sh: [[f64; 3]; 16],
}

/// Pulls `grads` on the projected quantities of `p` back to Gaussian `p.index`'s parameters;
/// adds the pose part to `pose`.
pub fn project_backward(
    g: &Gaussians,
    p: &Projected,
    grads: &ProjectedGrads,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
    pose: &mut PoseGradAccum,
) -> GaussianGrads {
    let i = p.index;
    let degree = sh_degree_used(g, options);
    let w = cam_from_world.rotation.to_rotation_matrix().into_inner();
    let t = cam_from_world.translation.vector;
    let q_unit = normalize_quat(g.quats[i]);
    let m = quat_to_rotation(&q_unit);
    let scales = g.log_scales[i].map(f64::exp);
    let rs = m * Matrix3::from_diagonal(&scales);
    let cov_world = rs * rs.transpose();
    let cov_cam = w * cov_world * w.transpose();
    let jac = projection_jacobian(&p.mean_cam, camera);
    let mut out = GaussianGrads::default();

    // conic = cov2d⁻¹  ⇒  dL/dcov2d = −conicᵀ G conicᵀ.
    let g_cov2d = -p.conic.transpose() * grads.conic * p.conic.transpose();
    let opacity_base = sigmoid(g.opacity_logits[i]);
    let mut g_cov_raw = g_cov2d;
    let g_opacity_base = if options.antialiased {
        // comp = sqrt(det raw / det blurred); d comp = ½ comp (raw⁻ᵀ − blurred⁻ᵀ) : d raw.
        let det_raw = p.cov2d_raw.determinant();
        let comp = (det_raw.max(0.0) / p.cov2d.determinant()).sqrt();
        if det_raw > 0.0 {
            let raw_inv_t = Matrix2::new(
                p.cov2d_raw[(1, 1)],
                -p.cov2d_raw[(1, 0)],
                -p.cov2d_raw[(0, 1)],
                p.cov2d_raw[(0, 0)],
            ) / det_raw;
            g_cov_raw +=
                (raw_inv_t - p.conic.transpose()) * (0.5 * comp * opacity_base * grads.opacity);
        }
        grads.opacity * comp
    } else {
        grads.opacity
    };
    out.opacity_logit = g_opacity_base * opacity_base * (1.0 - opacity_base);

    // cov2d_raw = J Σc Jᵀ.
    let g_cov_cam = jac.transpose() * g_cov_raw * jac;
    let g_jac = g_cov_raw * jac * cov_cam.transpose() + g_cov_raw.transpose() * jac * cov_cam;
    // Σc = W Σ Wᵀ.
    let g_cov_world = w.transpose() * g_cov_cam * w;
    pose.rotation += g_cov_cam * w * cov_world.transpose() + g_cov_cam.transpose() * w * cov_world;
    // Σ = A Aᵀ with A = M S.
    let g_rs = (g_cov_world + g_cov_world.transpose()) * rs;
    let mut g_m = Matrix3::zeros();
    for a in 0..3 {
        for b in 0..3 {
            g_m[(a, b)] = g_rs[(a, b)] * scales[b];
            out.log_scale[b] += g_rs[(a, b)] * m[(a, b)] * scales[b];
        }
    }

    // normal = σ W m_k with the sign σ fixed (piecewise constant).
    let k = shortest_axis(&g.log_scales[i]);
    let axis_cam = w * m.column(k);
    let sign = if axis_cam.dot(&p.mean_cam) > 0.0 {
        -1.0
    } else {
        1.0
    };
    let g_axis = w.transpose() * grads.normal * sign;
    for a in 0..3 {
        g_m[(a, k)] += g_axis[a];
    }
    pose.rotation += grads.normal * m.column(k).transpose() * sign;
    out.quat = normalize_quat_vjp(g.quats[i], quat_to_rotation_vjp(&q_unit, &g_m));

    // Camera-frame mean: J's dependence, the 2D mean, and the composited depth.
    let (x, y, z) = (p.mean_cam.x, p.mean_cam.y, p.mean_cam.z);
    let (fx, fy) = (camera.fx, camera.fy);
    let (z2, z3) = (z * z, z * z * z);
    let mut g_cam = Vector3::new(
        -fx / z2 * g_jac[(0, 2)],
        -fy / z2 * g_jac[(1, 2)],
        -fx / z2 * g_jac[(0, 0)] - fy / z2 * g_jac[(1, 1)]
            + 2.0 * fx * x / z3 * g_jac[(0, 2)]
            + 2.0 * fy * y / z3 * g_jac[(1, 2)],
    );
    g_cam += Vector3::new(
        fx / z * grads.mean2d.x,
        fy / z * grads.mean2d.y,
        -fx * x / z2 * grads.mean2d.x - fy * y / z2 * grads.mean2d.y,
    );
    g_cam.z += grads.depth;
    // mean_cam = W μ + t.
    out.mean += w.transpose() * g_cam;
    pose.rotation += g_cam * g.means[i].transpose();
    pose.translation += g_cam;

    // Colour: c = max(SH(dir) + 0.5, 0), dir = normalize(μ − centre), centre = −Wᵀ t.
    let (color_raw_positive, dir, dir_len) = {
        let centre = -w.transpose() * t;
        let v = g.means[i] - centre;
        let dir = v.normalize();
        let b = basis(degree, &dir);
        let pos = [0, 1, 2].map(|c| {
            (0..num_coeffs(degree))
                .map(|kk| g.sh[i][kk][c] * b[kk])
                .sum::<f64>()
                + 0.5
                >= 0.0
        });
        (pos, dir, v.norm())
    };
    let b = basis(degree, &dir);
    let bg = basis_gradient(degree, &dir);
    let mut g_dir = Vector3::zeros();
    for (c, (&positive, &gc)) in color_raw_positive.iter().zip(&grads.color).enumerate() {
        if !positive {
            continue;
        }
        for kk in 0..num_coeffs(degree) {
            out.sh[kk][c] = gc * b[kk];
            g_dir += bg[kk] * (gc * g.sh[i][kk][c]);
        }
    }
    let g_v = (g_dir - dir * dir.dot(&g_dir)) / dir_len;
    out.mean += g_v;
    // centre = −Wᵀ t, dL/dcentre = −g_v.
    let g_centre = -g_v;
    pose.translation += -(w * g_centre);
    pose.rotation += -(t * g_centre.transpose());
    out
}
