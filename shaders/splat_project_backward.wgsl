// Projection backward: one thread per Gaussian pulls the rasterizer's gradients on its projected
// record (layout::ProjectedGradsGpu) back to its scene parameters (a gradient SceneBuffers,
// overwritten; culled Gaussians get zeros), as splat::reference::project::project_backward, and
// its share of the pose gradient, reduced deterministically: a tree per workgroup into
// `partials` (6 f32 per workgroup), then `reduce_pose` (one workgroup) into `pose_grad`.
// Compiled after splat_project_common.wgsl (model, scene/uniform bindings 0..=5, 15, 16); the forward
// intermediates are recomputed by `project_gaussian`, the forward record only says "culled".
//
// Pose gradient: the se(3) tangent [ρ, φ] of the left perturbation cam_from_world ←
// exp(ξ)·cam_from_world, under which a camera-frame point moves by δx_cam = ρ + φ × x_cam and
// camera-frame directions by φ × d. So each camera-frame quantity contributes directly:
//   mean:        ρ += g_cam,        φ += x_cam × g_cam
//   covariance:  φ += Σ_k M_k × ∂L/∂M_k   (M = W R S, columns M_k the scaled axes, camera frame)
//   normal:      φ += n_cam × ∂L/∂n_cam
//   view dir.:   ρ += W·∂L/∂centre'   (the centre −Wᵀt moves by −Wᵀρ and not with φ)
// This equals PoseGradAccum::to_tangent of the reference's matrix accumulators, but stays in the
// camera frame, where f32 loses nothing to the size of the world coordinates.

@group(0) @binding(6) var<storage, read> projected: array<Projected>;
@group(0) @binding(7) var<storage, read> projected_grads: array<f32>;
@group(0) @binding(8) var<storage, read_write> grad_means: array<f32>;
@group(0) @binding(9) var<storage, read_write> grad_log_scales: array<f32>;
@group(0) @binding(10) var<storage, read_write> grad_quats: array<f32>;
@group(0) @binding(11) var<storage, read_write> grad_opacity_logits: array<f32>;
// Split at split.sh_split as the scene's SH (splat_project_common.wgsl): Gaussians
// [sh_split, n) write `grad_sh_hi`.
@group(0) @binding(12) var<storage, read_write> grad_sh: array<f32>;
@group(0) @binding(17) var<storage, read_write> grad_sh_hi: array<f32>;
// 6 f32 per workgroup of the backward pass: [ρ, φ] partial sums.
@group(0) @binding(13) var<storage, read_write> partials: array<f32>;
// [ρx, ρy, ρz, φx, φy, φz].
@group(0) @binding(14) var<storage, read_write> pose_grad: array<f32>;

// layout::proj_grad offsets.
const PG_STRIDE: u32 = 16u;
const PG_MEAN2D: u32 = 0u;
const PG_CONIC: u32 = 2u;
const PG_OPACITY: u32 = 5u;
const PG_COLOR: u32 = 6u;
const PG_NORMAL: u32 = 9u;
const PG_DEPTH: u32 = 12u;

var<workgroup> wg_rho: array<vec3f, WG>;
var<workgroup> wg_phi: array<vec3f, WG>;

struct PoseTangent {
    rho: vec3f,
    phi: vec3f,
}

fn pg3(base: u32) -> vec3f {
    return vec3f(projected_grads[base], projected_grads[base + 1u], projected_grads[base + 2u]);
}

fn write_grads(i: u32, mean: vec3f, log_scale: vec3f, quat: vec4f, logit: f32) {
    for (var c = 0u; c < 3u; c++) {
        grad_means[3u * i + c] = mean[c];
        grad_log_scales[3u * i + c] = log_scale[c];
    }
    for (var c = 0u; c < 4u; c++) {
        grad_quats[4u * i + c] = quat[c];
    }
    grad_opacity_logits[i] = logit;
}

fn write_zero_grads(i: u32) {
    write_grads(i, vec3f(0.0), vec3f(0.0), vec4f(0.0), 0.0);
    for (var j = 0u; j < SH_STRIDE; j++) {
        write_grad_sh(i, j, 0.0);
    }
}

// Entry j (of SH_STRIDE) of Gaussian i's SH gradient, in whichever half holds i.
fn write_grad_sh(i: u32, j: u32, value: f32) {
    if i < split.sh_split {
        grad_sh[i * SH_STRIDE + j] = value;
    } else {
        grad_sh_hi[(i - split.sh_split) * SH_STRIDE + j] = value;
    }
}

// Pulls a gradient on the entries of quat_to_rotation(q) (g[c][r] = ∂L/∂R_rc) back to the unit
// quaternion q = (w, x, y, z), as geometry::quaternion::quat_to_rotation_vjp.
fn quat_to_rotation_vjp(q: vec4f, g: mat3x3f) -> vec4f {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    let g00 = g[0][0];
    let g01 = g[1][0];
    let g02 = g[2][0];
    let g10 = g[0][1];
    let g11 = g[1][1];
    let g12 = g[2][1];
    let g20 = g[0][2];
    let g21 = g[1][2];
    let g22 = g[2][2];
    let gw = -z * g01 + y * g02 + z * g10 - x * g12 - y * g20 + x * g21;
    let gx = y * g01 + z * g02 + y * g10 - 2.0 * x * g11 - w * g12 + z * g20 + w * g21
        - 2.0 * x * g22;
    let gy = -2.0 * y * g00 + x * g01 + w * g02 + x * g10 + z * g12 - w * g20 + z * g21
        - 2.0 * y * g22;
    let gz = -2.0 * z * g00 - w * g01 + x * g02 + w * g10 - 2.0 * z * g11 + y * g12 + x * g20
        + y * g21;
    return 2.0 * vec4f(gw, gx, gy, gz);
}

// Σ_k weight_k ∇Y_k(d): the gradient of an SH expansion with respect to the (unnormalized) world
// direction components at d; weights past the degree in use are zero.
fn sh_basis_vjp(d: vec3f, weight: array<f32, 16>) -> vec3f {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    var g = SH_C1 * vec3f(-weight[3], -weight[1], weight[2]);
    g += weight[4] * SH_C2_0 * vec3f(y, x, 0.0);
    g += weight[5] * SH_C2_1 * vec3f(0.0, z, y);
    g += weight[6] * SH_C2_2 * vec3f(-2.0 * x, -2.0 * y, 4.0 * z);
    g += weight[7] * SH_C2_3 * vec3f(z, 0.0, x);
    g += weight[8] * SH_C2_4 * vec3f(2.0 * x, -2.0 * y, 0.0);
    g += weight[9] * SH_C3_0 * vec3f(6.0 * x * y, 3.0 * xx - 3.0 * yy, 0.0);
    g += weight[10] * SH_C3_1 * vec3f(y * z, x * z, x * y);
    g += weight[11] * SH_C3_2 * vec3f(-2.0 * x * y, 4.0 * zz - xx - 3.0 * yy, 8.0 * y * z);
    g += weight[12] * SH_C3_3 * vec3f(-6.0 * x * z, -6.0 * y * z, 6.0 * zz - 3.0 * xx - 3.0 * yy);
    g += weight[13] * SH_C3_4 * vec3f(4.0 * zz - 3.0 * xx - yy, -2.0 * x * y, 8.0 * x * z);
    g += weight[14] * SH_C3_5 * vec3f(2.0 * x * z, -2.0 * y * z, xx - yy);
    g += weight[15] * SH_C3_6 * vec3f(3.0 * xx - 3.0 * yy, -6.0 * x * y, 0.0);
    return g;
}

// Writes the gradient of SH coefficient k (zero when not `used`) of Gaussian i for the colour
// cotangent g (clamped channels zeroed) and returns the coefficient's weight in the direction
// gradient, g·c_k.
fn sh_coeff_grad(i: u32, k: u32, used: bool, basis: f32, coeff: vec3f, g: vec3f) -> f32 {
    var g_coeff = vec3f(0.0);
    var weight = 0.0;
    if used {
        g_coeff = g * basis;
        weight = dot(g, coeff);
    }
    write_grad_sh(i, 3u * k, g_coeff.x);
    write_grad_sh(i, 3u * k + 1u, g_coeff.y);
    write_grad_sh(i, 3u * k + 2u, g_coeff.z);
    return weight;
}

// Writes Gaussian i's parameter gradients; returns its pose contribution.
fn backward_one(i: u32) -> PoseTangent {
    var pose: PoseTangent;
    let record = projected[i];
    let v = project_gaussian(i);
    // The forward record decides (the rasterizer only saw non-culled ones); the recomputation
    // agrees, and guards the arithmetic below if it ever did not.
    if record.opacity == 0.0 || !v.ok {
        write_zero_grads(i);
        return pose;
    }
    let base = i * PG_STRIDE;
    let g_mean2d = vec2f(projected_grads[base + PG_MEAN2D], projected_grads[base + PG_MEAN2D + 1u]);
    // Conic cotangent (a, b, c) with b = G₀₁ + G₁₀; the chain below depends only on the
    // symmetric part of the full-matrix gradient, [[a, b/2], [b/2, c]].
    let g_conic = pg3(base + PG_CONIC);
    let g_opacity = projected_grads[base + PG_OPACITY];
    let g_color = pg3(base + PG_COLOR);
    let g_normal_cam = pg3(base + PG_NORMAL);
    let g_depth = projected_grads[base + PG_DEPTH];

    let rot_cw = u.rotation;
    let fx = u.focal.x;
    let fy = u.focal.y;

    // Conic Q = Σ2D⁻¹  ⇒  ∂L/∂Σ2D = −Q G Q (Q, G symmetric), and with Σ2D_raw = A Aᵀ,
    // ∂L/∂A = 2 ∂L/∂Σ2D_raw · A = −2 Q G (Q A). P = Q A is not formed from the f32 conic: along
    // the long axis of a thin Gaussian that product cancels (relative error ε·cond Σ2D; measured:
    // 5% on the log-scale gradient of one elongated Gaussian of the random tests). Instead adj(Σ2D)·A = [Â₁ × d + ê Â₀;
    // ê Â₁ − Â₀ × d]/κ³ with d the closed-form minors (Â = κA, ê = κ²·eps2d), so
    // P = κ (…) / det_scaled; every factor is accurate.
    let q = mat2x2f(v.conic.x, v.conic.y, v.conic.y, v.conic.z);
    let g_q = mat2x2f(g_conic.x, 0.5 * g_conic.y, 0.5 * g_conic.y, g_conic.z);
    let kappa = sqrt(v.kappa2);
    let a0_scaled = kappa * v.a0;
    let a1_scaled = kappa * v.a1;
    let eps_scaled = u.eps2d * v.kappa2;
    let cross0 = cross(a0_scaled, v.minors);
    let cross1 = cross(a1_scaled, v.minors);
    let p_scale = kappa / v.det_scaled;
    let p0 = (cross1 + eps_scaled * a0_scaled) * p_scale;
    let p1 = (eps_scaled * a1_scaled - cross0) * p_scale;
    // Z = −G P (+ the anti-aliasing term below), so that ∂L/∂A = 2 Q Z.
    var z0 = -(g_q[0][0] * p0 + g_q[1][0] * p1);
    var z1 = -(g_q[0][1] * p0 + g_q[1][1] * p1);

    // Opacity o = sigmoid(logit)·comp (comp = 1 unless anti-aliased).
    var g_opacity_base = g_opacity;
    if u.antialiased == 1u {
        g_opacity_base = g_opacity * v.compensation;
        if v.det_raw_scaled > 0.0 {
            // ∂comp/∂Σ2D_raw = ½ comp (Σ2D_raw⁻¹ − Σ2D⁻¹) = ½ comp·eps2d·Q Σ2D_raw⁻¹ (they
            // commute; no cancellation when Σ2D_raw ≫ eps2d). Its part of ∂L/∂A is
            // 2 Q (w·eps2d·P_raw), P_raw = Σ2D_raw⁻¹ A from the minors as P above.
            let p_raw_scale = kappa / v.det_raw_scaled;
            let weight = 0.5 * v.compensation * v.opacity_base * g_opacity * u.eps2d;
            z0 += (weight * p_raw_scale) * cross1;
            z1 -= (weight * p_raw_scale) * cross0;
        }
    }
    // sigmoid' = σ(x)σ(−x), without the cancellation of 1 − σ(x) near 1.
    let logit = opacity_logits[i];
    let g_logit = g_opacity_base * v.opacity_base * sigmoid(-logit);

    // ∂L/∂A = 2 Q Z (rows g_a0, g_a1).
    let g_a0 = 2.0 * (q[0][0] * z0 + q[1][0] * z1);
    let g_a1 = 2.0 * (q[0][1] * z0 + q[1][1] * z1);
    // A_rk = s_k·(J_r · axis_k): log-scales, ∂L/∂log s_k = A_kᵀ ∂L/∂A_k = 2 P_kᵀ Z_k …
    let g_log_scale = 2.0 * (p0 * z0 + p1 * z1);
    // … M = W R S (camera frame, columns M_k = s_k axis_k): ∂L/∂M_k = Jᵀ ∂L/∂A_k …
    let ax = v.axes_cam;
    var g_m_cam: mat3x3f;
    for (var k = 0u; k < 3u; k++) {
        g_m_cam[k] = v.jac0 * g_a0[k] + v.jac1 * g_a1[k];
    }
    // … and J (its rows; ∂L/∂J = ∂L/∂A · Mᵀ).
    let m_cam = mat3x3f(ax[0] * v.scale.x, ax[1] * v.scale.y, ax[2] * v.scale.z);
    let g_jac0 = m_cam * g_a0;
    let g_jac1 = m_cam * g_a1;

    // R (local → world) from M = W R S: ∂L/∂R_k = s_k Wᵀ ∂L/∂M_k; the normal n = ±W R_k adds
    // ±Wᵀ ∂L/∂n to its column (the sign is piecewise constant).
    let rot_wc = transpose(rot_cw);
    var g_rot: mat3x3f;
    for (var k = 0u; k < 3u; k++) {
        g_rot[k] = v.scale[k] * (rot_wc * g_m_cam[k]);
    }
    // (Selects, not g_rot[v.axis]: a matrix indexed by a variable lives in memory on lavapipe.)
    let g_axis = v.normal_sign * (rot_wc * g_normal_cam);
    g_rot[0] += select(vec3f(0.0), g_axis, v.axis == 0u);
    g_rot[1] += select(vec3f(0.0), g_axis, v.axis == 1u);
    g_rot[2] += select(vec3f(0.0), g_axis, v.axis == 2u);
    // Through the normalization to the stored quaternion: (g − û(û·g)) / |q|.
    let g_quat_unit = quat_to_rotation_vjp(v.quat_unit, g_rot);
    let g_quat = (g_quat_unit - v.quat_unit * dot(v.quat_unit, g_quat_unit)) / v.quat_norm;

    // Camera-frame mean: through J, the 2D mean, and the composited depth.
    let x = v.mean_cam.x;
    let y = v.mean_cam.y;
    let z = v.mean_cam.z;
    let z2 = z * z;
    let z3 = z2 * z;
    var g_cam = vec3f(
        -fx / z2 * g_jac0.z,
        -fy / z2 * g_jac1.z,
        -fx / z2 * g_jac0.x - fy / z2 * g_jac1.y + 2.0 * fx * x / z3 * g_jac0.z
            + 2.0 * fy * y / z3 * g_jac1.z,
    );
    g_cam += vec3f(
        fx / z * g_mean2d.x,
        fy / z * g_mean2d.y,
        -fx * x / z2 * g_mean2d.x - fy * y / z2 * g_mean2d.y,
    );
    g_cam.z += g_depth;

    // Colour c = max(SH(dir) + 0.5, 0): clamped channels pass nothing (g). Coefficient by
    // coefficient with constant indices (`load_sh` says why).
    let n_coeffs = sh_coeffs_used();
    let g = select(vec3f(0.0), g_color, v.color_raw >= vec3f(0.0));
    let b = sh_basis(v.dir_world);
    let c = v.sh;
    var sh_weight: array<f32, 16>;
    sh_weight[0] = sh_coeff_grad(i, 0u, true, b[0], c[0], g);
    sh_weight[1] = sh_coeff_grad(i, 1u, n_coeffs > 1u, b[1], c[1], g);
    sh_weight[2] = sh_coeff_grad(i, 2u, n_coeffs > 2u, b[2], c[2], g);
    sh_weight[3] = sh_coeff_grad(i, 3u, n_coeffs > 3u, b[3], c[3], g);
    sh_weight[4] = sh_coeff_grad(i, 4u, n_coeffs > 4u, b[4], c[4], g);
    sh_weight[5] = sh_coeff_grad(i, 5u, n_coeffs > 5u, b[5], c[5], g);
    sh_weight[6] = sh_coeff_grad(i, 6u, n_coeffs > 6u, b[6], c[6], g);
    sh_weight[7] = sh_coeff_grad(i, 7u, n_coeffs > 7u, b[7], c[7], g);
    sh_weight[8] = sh_coeff_grad(i, 8u, n_coeffs > 8u, b[8], c[8], g);
    sh_weight[9] = sh_coeff_grad(i, 9u, n_coeffs > 9u, b[9], c[9], g);
    sh_weight[10] = sh_coeff_grad(i, 10u, n_coeffs > 10u, b[10], c[10], g);
    sh_weight[11] = sh_coeff_grad(i, 11u, n_coeffs > 11u, b[11], c[11], g);
    sh_weight[12] = sh_coeff_grad(i, 12u, n_coeffs > 12u, b[12], c[12], g);
    sh_weight[13] = sh_coeff_grad(i, 13u, n_coeffs > 13u, b[13], c[13], g);
    sh_weight[14] = sh_coeff_grad(i, 14u, n_coeffs > 14u, b[14], c[14], g);
    sh_weight[15] = sh_coeff_grad(i, 15u, n_coeffs > 15u, b[15], c[15], g);
    // dir = v/|v| with v = μ − centre (world): ∂L/∂v = (g − dir(dir·g)) / |v|.
    let g_dir = sh_basis_vjp(v.dir_world, sh_weight);
    let g_view_world = (g_dir - v.dir_world * dot(v.dir_world, g_dir)) / v.dist;

    // x_cam = W μ + t.
    let g_mean_world = rot_wc * g_cam + g_view_world;
    write_grads(i, g_mean_world, g_log_scale, g_quat, g_logit);

    // Pose (header comment): camera-frame contributions of the mean, the covariance, the normal,
    // and the camera centre that the view direction depends on.
    var phi_cov = vec3f(0.0);
    for (var k = 0u; k < 3u; k++) {
        phi_cov += cross(m_cam[k], g_m_cam[k]);
    }
    pose.rho = g_cam + rot_cw * g_view_world;
    pose.phi = cross(v.mean_cam, g_cam) + phi_cov + cross(v.normal_cam, g_normal_cam);
    return pose;
}

// Sums wg_rho / wg_phi over the workgroup into slot 0 (fixed order: deterministic).
fn reduce_workgroup(lid: u32) {
    for (var stride = WG / 2u; stride > 0u; stride /= 2u) {
        workgroupBarrier();
        if lid < stride {
            wg_rho[lid] += wg_rho[lid + stride];
            wg_phi[lid] += wg_phi[lid + stride];
        }
    }
}

fn num_blocks() -> u32 {
    return (u.num_gaussians + WG - 1u) / WG;
}

@compute @workgroup_size(WG)
fn project_backward(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = gaussian_index(wid, nwg, lid);
    var pose: PoseTangent;
    if i < u.num_gaussians {
        pose = backward_one(i);
    }
    wg_rho[lid] = pose.rho;
    wg_phi[lid] = pose.phi;
    reduce_workgroup(lid);
    let block = wid.x + wid.y * nwg.x;
    // A 2-D grid may have a few workgroups past the last block: they hold nothing.
    if lid == 0u && block < num_blocks() {
        for (var c = 0u; c < 3u; c++) {
            partials[6u * block + c] = wg_rho[0][c];
            partials[6u * block + 3u + c] = wg_phi[0][c];
        }
    }
}

// One workgroup: each thread sums a strided run of the partials, then a tree.
@compute @workgroup_size(WG)
fn reduce_pose(@builtin(local_invocation_index) lid: u32) {
    var rho = vec3f(0.0);
    var phi = vec3f(0.0);
    let blocks = num_blocks();
    for (var b = lid; b < blocks; b += WG) {
        rho += vec3f(partials[6u * b], partials[6u * b + 1u], partials[6u * b + 2u]);
        phi += vec3f(partials[6u * b + 3u], partials[6u * b + 4u], partials[6u * b + 5u]);
    }
    wg_rho[lid] = rho;
    wg_phi[lid] = phi;
    reduce_workgroup(lid);
    if lid == 0u {
        for (var c = 0u; c < 3u; c++) {
            pose_grad[c] = wg_rho[0][c];
            pose_grad[3u + c] = wg_phi[0][c];
        }
    }
}
