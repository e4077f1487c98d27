// Per-Gaussian projection shared by the forward (splat_project.wgsl) and backward
// (splat_project_backward.wgsl) kernels: the uniform block, the scene bindings, and
// `project_gaussian`, which both kernels run (the backward recomputes the forward's intermediates
// instead of storing them). The model is `splat::reference::project::project_gaussian`; the
// buffer layouts are `splat::gpu::layout` (keep the structs below in sync with it).
//
// Frames: `*_world` world coordinates, `*_cam` camera coordinates (x right, y down, z forward),
// `*_px` pixels (COLMAP convention), "local" the Gaussian's own axes. W = the rotation of
// cam_from_world (x_cam = W x_world + t).
//
// f32 notes (the reference is f64):
// - No NaN/Inf comparison is trusted: WGSL lets compilers assume finite floats, so `x != x` or
//   `x < inf` may be folded away. `is_finite` tests the exponent bits instead, and every value
//   that could have overflowed is tested that way before it is compared.
// - det Σ2D is not formed as a·c − b² (which cancels catastrophically for thin Gaussians seen
//   edge-on: relative error ε·ac/det, 1e-3 and worse for realistic scenes) but from the 2×2
//   minors of A = J·W·R·S (Cauchy–Binet, a sum of squares in closed form), plus the eps2d terms,
//   all non-negative. Everything 2D is scaled by κ² = 1/tr Σ2D first, so huge Gaussians (scales
//   e^30, Σ2D ~ 1e30 px², det ~ 1e60) neither overflow nor lose the conic. The backward reuses
//   the minors for Σ2D⁻¹·A (see there).

const WG: u32 = 256u;
const SH_STRIDE: u32 = 48u;

// Real SH constants of 3DGS / gsplat (src/splat/sh.rs).
const SH_C0: f32 = 0.28209479177387814;
const SH_C1: f32 = 0.4886025119029199;
const SH_C2_0: f32 = 1.0925484305920792;
const SH_C2_1: f32 = -1.0925484305920792;
const SH_C2_2: f32 = 0.31539156525252005;
const SH_C2_3: f32 = -1.0925484305920792;
const SH_C2_4: f32 = 0.5462742152960396;
const SH_C3_0: f32 = -0.5900435899266435;
const SH_C3_1: f32 = 2.890611442640554;
const SH_C3_2: f32 = -0.4570457994644658;
const SH_C3_3: f32 = 0.3731763325901154;
const SH_C3_4: f32 = -0.4570457994644658;
const SH_C3_5: f32 = 1.445305721320277;
const SH_C3_6: f32 = -0.5900435899266435;

// layout::RenderUniforms.
struct RenderUniforms {
    rotation: mat3x3f,       // W: cam_from_world rotation (columns)
    translation: vec3f,      // t: cam_from_world translation (camera frame)
    near: f32,
    focal: vec2f,
    principal: vec2f,
    image_size: vec2u,
    tile_count: vec2u,
    background: vec3f,
    eps2d: f32,
    alpha_min: f32,
    alpha_max: f32,
    transmittance_min: f32,
    max_mahalanobis_sq: f32,
    num_gaussians: u32,
    sh_degree: u32,
    antialiased: u32,
    _pad: u32,
}

// layout::ProjectedGpu (80 bytes; all zeros = culled).
struct Projected {
    mean2d: vec2f,
    depth: f32,
    opacity: f32,
    conic: vec3f,
    _pad0: f32,
    color: vec3f,
    _pad1: f32,
    normal: vec3f,
    _pad2: f32,
    extent: vec2f,
    m2_max: f32,
    _pad3: f32,
}

// layout::SceneBuffers: flat f32 per parameter.
@group(0) @binding(0) var<storage, read> means: array<f32>;
@group(0) @binding(1) var<storage, read> log_scales: array<f32>;
@group(0) @binding(2) var<storage, read> quats: array<f32>;
@group(0) @binding(3) var<storage, read> opacity_logits: array<f32>;
// The SH coefficients come in two bindings, Gaussians [0, sh_split) in `sh` and [sh_split, n) in
// `sh_hi` (re-indexed from 0), so that scenes whose SH buffer exceeds one storage binding's size
// limit still bind (project.rs: `ShSplit`). When the buffer fits, sh_split = n and `sh_hi` is
// bound but never read.
@group(0) @binding(4) var<storage, read> sh: array<f32>;
@group(0) @binding(5) var<storage, read> u: RenderUniforms;
@group(0) @binding(15) var<storage, read> sh_hi: array<f32>;

// project.rs: ShSplitUniforms (16 bytes).
struct ShSplit {
    sh_split: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}
@group(0) @binding(16) var<storage, read> split: ShSplit;

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn is_finite3(v: vec3f) -> bool {
    return is_finite(v.x) && is_finite(v.y) && is_finite(v.z);
}

// Gaussian index of an invocation; grids wider than the per-dimension limit fold into y.
fn gaussian_index(wid: vec3u, nwg: vec3u, lid: u32) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid;
}

// (degree + 1)², the degree clamped to 3 so that no index leaves the 16 stored coefficients.
fn sh_coeffs_used() -> u32 {
    let degree = min(u.sh_degree, 3u);
    return (degree + 1u) * (degree + 1u);
}

fn load_mean(i: u32) -> vec3f {
    return vec3f(means[3u * i], means[3u * i + 1u], means[3u * i + 2u]);
}

fn load_log_scale(i: u32) -> vec3f {
    return vec3f(log_scales[3u * i], log_scales[3u * i + 1u], log_scales[3u * i + 2u]);
}

// SH coefficient k of Gaussian i, one value per channel.
fn sh_coeff(i: u32, k: u32) -> vec3f {
    if i < split.sh_split {
        let base = i * SH_STRIDE + 3u * k;
        return vec3f(sh[base], sh[base + 1u], sh[base + 2u]);
    }
    let base = (i - split.sh_split) * SH_STRIDE + 3u * k;
    return vec3f(sh_hi[base], sh_hi[base + 1u], sh_hi[base + 2u]);
}

// The SH coefficients in use of Gaussian i, each loaded once (the rest stay zero). Every index
// into the array is a constant: lavapipe keeps a private array indexed by a loop variable in
// memory and reads storage lane by lane, so the loops over coefficients that read `sh` again
// for the finiteness test, the colour and the backward's weights cost more than the rest of
// the projection together.
fn load_sh(i: u32, n_coeffs: u32) -> array<vec3f, 16> {
    var c: array<vec3f, 16>;
    c[0] = sh_coeff(i, 0u);
    if n_coeffs > 1u {
        c[1] = sh_coeff(i, 1u);
        c[2] = sh_coeff(i, 2u);
        c[3] = sh_coeff(i, 3u);
    }
    if n_coeffs > 4u {
        c[4] = sh_coeff(i, 4u);
        c[5] = sh_coeff(i, 5u);
        c[6] = sh_coeff(i, 6u);
        c[7] = sh_coeff(i, 7u);
        c[8] = sh_coeff(i, 8u);
    }
    if n_coeffs > 9u {
        c[9] = sh_coeff(i, 9u);
        c[10] = sh_coeff(i, 10u);
        c[11] = sh_coeff(i, 11u);
        c[12] = sh_coeff(i, 12u);
        c[13] = sh_coeff(i, 13u);
        c[14] = sh_coeff(i, 14u);
        c[15] = sh_coeff(i, 15u);
    }
    return c;
}

// Whether every coefficient of `load_sh` is finite (those not in use are zeros).
fn sh_finite(c: array<vec3f, 16>) -> bool {
    let a = is_finite3(c[0]) && is_finite3(c[1]) && is_finite3(c[2]) && is_finite3(c[3]);
    let b = is_finite3(c[4]) && is_finite3(c[5]) && is_finite3(c[6]) && is_finite3(c[7]);
    let d = is_finite3(c[8]) && is_finite3(c[9]) && is_finite3(c[10]) && is_finite3(c[11]);
    let e = is_finite3(c[12]) && is_finite3(c[13]) && is_finite3(c[14]) && is_finite3(c[15]);
    return a && b && d && e;
}

// 0.5 + Σ_{k < n_coeffs} c_k·basis_k per channel, summed in k order.
fn sh_color(c: array<vec3f, 16>, basis: array<f32, 16>, n_coeffs: u32) -> vec3f {
    var color = vec3f(0.5);
    color += c[0] * basis[0];
    if n_coeffs > 1u {
        color += c[1] * basis[1];
        color += c[2] * basis[2];
        color += c[3] * basis[3];
    }
    if n_coeffs > 4u {
        color += c[4] * basis[4];
        color += c[5] * basis[5];
        color += c[6] * basis[6];
        color += c[7] * basis[7];
        color += c[8] * basis[8];
    }
    if n_coeffs > 9u {
        color += c[9] * basis[9];
        color += c[10] * basis[10];
        color += c[11] * basis[11];
        color += c[12] * basis[12];
        color += c[13] * basis[13];
        color += c[14] * basis[14];
        color += c[15] * basis[15];
    }
    return color;
}

// 1 / (1 + e^−x) without overflowing e^−x (compilers may not honour IEEE infinities).
fn sigmoid(x: f32) -> f32 {
    if x >= 0.0 {
        return 1.0 / (1.0 + exp(-x));
    }
    let e = exp(x);
    return e / (1.0 + e);
}

// Rotation local → world of a unit quaternion q = (w, x, y, z) (Hamilton; columns are the local
// axes in world coordinates), as geometry::quaternion::quat_to_rotation.
fn quat_to_rotation(q: vec4f) -> mat3x3f {
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    return mat3x3f(
        vec3f(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        vec3f(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        vec3f(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    );
}

// The 16 SH basis values at the unit world direction d (entries past the degree in use are never
// read; callers index it with constants only, see `load_sh`).
fn sh_basis(d: vec3f) -> array<f32, 16> {
    var b: array<f32, 16>;
    let x = d.x;
    let y = d.y;
    let z = d.z;
    b[0] = SH_C0;
    b[1] = -SH_C1 * y;
    b[2] = SH_C1 * z;
    b[3] = -SH_C1 * x;
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    b[4] = SH_C2_0 * x * y;
    b[5] = SH_C2_1 * y * z;
    b[6] = SH_C2_2 * (2.0 * zz - xx - yy);
    b[7] = SH_C2_3 * x * z;
    b[8] = SH_C2_4 * (xx - yy);
    b[9] = SH_C3_0 * y * (3.0 * xx - yy);
    b[10] = SH_C3_1 * x * y * z;
    b[11] = SH_C3_2 * y * (4.0 * zz - xx - yy);
    b[12] = SH_C3_3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
    b[13] = SH_C3_4 * x * (4.0 * zz - xx - yy);
    b[14] = SH_C3_5 * z * (xx - yy);
    b[15] = SH_C3_6 * x * (xx - 3.0 * yy);
    return b;
}

// Everything the projection of one Gaussian computes; `ok == false` means culled (the other
// fields are then meaningless).
struct View {
    ok: bool,
    mean_world: vec3f,
    mean_cam: vec3f,
    log_scale: vec3f,
    scale: vec3f,
    // Stored quaternion's norm, and the unit quaternion (w, x, y, z).
    quat_norm: f32,
    quat_unit: vec4f,
    // R: local → world.
    rot: mat3x3f,
    // W·R: columns are the local axes in the camera frame.
    axes_cam: mat3x3f,
    // Rows of the projection Jacobian J = ∂(u, v)_px / ∂x_cam.
    jac0: vec3f,
    jac1: vec3f,
    // Rows of A = J·W·R·S (px per local unit): Σ2D_raw = A·Aᵀ.
    a0: vec3f,
    a1: vec3f,
    // Σ2D_raw = J W Σ Wᵀ Jᵀ as (a, b, c), px², and Σ2D = Σ2D_raw + eps2d·I.
    cov_raw: vec3f,
    cov: vec3f,
    // κ² = 1 / tr Σ2D, and det Σ2D_raw·κ⁴, det Σ2D·κ⁴ (both in [0, 1/4]).
    kappa2: f32,
    // κ²·(D₁₂, D₂₀, D₀₁), D_km = A₀ₖA₁ₘ − A₀ₘA₁ₖ the 2×2 minors of A (closed form).
    minors: vec3f,
    det_raw_scaled: f32,
    det_scaled: f32,
    conic: vec3f,
    // sqrt(det Σ2D_raw / det Σ2D) (anti-aliasing compensation; used only when enabled).
    compensation: f32,
    opacity_base: f32,
    opacity: f32,
    mean2d: vec2f,
    // Unit world direction camera centre → mean, and that distance.
    dir_world: vec3f,
    dist: f32,
    // The SH coefficients in use (`load_sh`), and Σ_k sh_k·Y_k(dir) + 0.5 per channel, before
    // the clamp at 0.
    sh: array<vec3f, 16>,
    color_raw: vec3f,
    color: vec3f,
    // Index of the shortest local axis, the facing sign, and the camera-frame normal.
    axis: u32,
    normal_sign: f32,
    normal_cam: vec3f,
    extent: vec2f,
    m2_max: f32,
}

// Projects Gaussian i, or returns ok = false when the reference's culling rule drops it (see
// splat::reference::project's module docs; also when an f32 intermediate overflows).
fn project_gaussian(i: u32) -> View {
    var v: View;
    v.ok = false;

    // Parameters in use must be finite.
    v.mean_world = load_mean(i);
    v.log_scale = load_log_scale(i);
    let q = vec4f(quats[4u * i], quats[4u * i + 1u], quats[4u * i + 2u], quats[4u * i + 3u]);
    let logit = opacity_logits[i];
    if !(is_finite3(v.mean_world) && is_finite3(v.log_scale) && is_finite3(q.xyz)
        && is_finite(q.w) && is_finite(logit)) {
        return v;
    }
    let n_coeffs = sh_coeffs_used();
    v.sh = load_sh(i, n_coeffs);
    if !sh_finite(v.sh) {
        return v;
    }
    if all(q == vec4f(0.0)) {
        return v;
    }

    // Near-plane cull on the camera-frame depth.
    let rot_cw = u.rotation;
    v.mean_cam = rot_cw * v.mean_world + u.translation;
    if !is_finite3(v.mean_cam) || !(v.mean_cam.z >= u.near) {
        return v;
    }

    // Normalize through the largest component so that |q|² cannot overflow or underflow.
    let q_max = max(max(abs(q.x), abs(q.y)), max(abs(q.z), abs(q.w)));
    let q_scaled = q / q_max;
    let q_scaled_norm = length(q_scaled);
    v.quat_unit = q_scaled / q_scaled_norm;
    v.quat_norm = q_max * q_scaled_norm;
    v.rot = quat_to_rotation(v.quat_unit);
    v.axes_cam = rot_cw * v.rot;
    v.scale = exp(v.log_scale);
    if !is_finite3(v.scale) {
        return v;
    }

    // EWA: Σ2D_raw = A·Aᵀ, A = J·(W R S). Column k of W R S is scale_k times local axis k (cam).
    let x = v.mean_cam.x;
    let y = v.mean_cam.y;
    let z = v.mean_cam.z;
    let fx = u.focal.x;
    let fy = u.focal.y;
    v.jac0 = vec3f(fx / z, 0.0, -fx * x / (z * z));
    v.jac1 = vec3f(0.0, fy / z, -fy * y / (z * z));
    let ax = v.axes_cam;
    v.a0 = v.scale * vec3f(dot(v.jac0, ax[0]), dot(v.jac0, ax[1]), dot(v.jac0, ax[2]));
    v.a1 = v.scale * vec3f(dot(v.jac1, ax[0]), dot(v.jac1, ax[1]), dot(v.jac1, ax[2]));
    v.cov_raw = vec3f(dot(v.a0, v.a0), dot(v.a0, v.a1), dot(v.a1, v.a1));
    v.cov = v.cov_raw + vec3f(u.eps2d, 0.0, u.eps2d);
    let trace = v.cov.x + v.cov.z;
    if !is_finite3(v.cov) || !is_finite(trace) || !(trace > 0.0) {
        return v;
    }
    v.kappa2 = 1.0 / trace;
    let kappa = sqrt(v.kappa2);

    // det Σ2D_raw = Σ_k minor_k(A)², minor_k = (fx fy / z³)·s_i s_j·(x_cam · axis_k) with
    // {i, j, k} = {0, 1, 2} (Cauchy–Binet: the rows of J cross to (fx fy / z³)·x_cam, and the
    // cross product of two scaled orthonormal axes is the third). Scaled by κ² each factor is
    // bounded, so nothing overflows.
    let gx = kappa * fx / z;
    let gy = kappa * fy / z;
    let s = v.scale;
    let minor0 = (gx * s.y) * (gy * s.z) * (dot(v.mean_cam, ax[0]) / z);
    let minor1 = (gx * s.z) * (gy * s.x) * (dot(v.mean_cam, ax[1]) / z);
    let minor2 = (gx * s.x) * (gy * s.y) * (dot(v.mean_cam, ax[2]) / z);
    v.minors = vec3f(minor0, minor1, minor2);
    v.det_raw_scaled = dot(v.minors, v.minors);
    // det(Σ2D_raw + eI) = det Σ2D_raw + e·tr Σ2D_raw + e², every term ≥ 0.
    let eps_scaled = u.eps2d * v.kappa2;
    let trace_raw_scaled = (v.cov_raw.x + v.cov_raw.z) * v.kappa2;
    v.det_scaled = v.det_raw_scaled + eps_scaled * trace_raw_scaled + eps_scaled * eps_scaled;
    let positive_definite = is_finite(v.det_scaled) && v.det_scaled > 0.0 && v.cov.x > 0.0;
    if !positive_definite {
        return v;
    }
    // Σ2D⁻¹ = adj(Σ2D)/det = adj(κ² Σ2D)·κ² / (det·κ⁴).
    let cov_scaled = v.cov * v.kappa2;
    v.conic = vec3f(cov_scaled.z, -cov_scaled.y, cov_scaled.x) * (v.kappa2 / v.det_scaled);

    v.opacity_base = sigmoid(logit);
    v.compensation = sqrt(max(v.det_raw_scaled, 0.0) / v.det_scaled);
    v.opacity = v.opacity_base;
    if u.antialiased == 1u {
        v.opacity *= v.compensation;
    }
    v.mean2d = vec2f(fx * x / z + u.principal.x, fy * y / z + u.principal.y);

    // Colour from SH along the world direction camera centre → mean (centre = −Wᵀ t).
    let centre_world = -(transpose(rot_cw) * u.translation);
    let to_mean_world = v.mean_world - centre_world;
    v.dist = length(to_mean_world);
    if !is_finite(v.dist) || !(v.dist > 0.0) {
        return v;
    }
    v.dir_world = to_mean_world / v.dist;
    v.color_raw = sh_color(v.sh, sh_basis(v.dir_world), n_coeffs);
    v.color = max(v.color_raw, vec3f(0.0));

    // Normal: the shortest local axis (first on ties) in the camera frame, facing the camera.
    var k_short = 0u;
    if v.log_scale.y < v.log_scale[k_short] {
        k_short = 1u;
    }
    if v.log_scale.z < v.log_scale[k_short] {
        k_short = 2u;
    }
    v.axis = k_short;
    // Selects, not ax[k_short]: a matrix indexed by a variable lives in memory on lavapipe.
    let axis_cam = select(select(ax[0], ax[1], k_short == 1u), ax[2], k_short == 2u);
    v.normal_sign = select(1.0, -1.0, dot(axis_cam, v.mean_cam) > 0.0);
    v.normal_cam = v.normal_sign * axis_cam;

    let finite = is_finite(v.mean2d.x) && is_finite(v.mean2d.y) && is_finite3(v.conic)
        && is_finite(v.opacity) && is_finite3(v.color) && is_finite3(v.normal_cam);
    if !finite {
        return v;
    }

    // Projected::bounding_half_extents: contributions need m² ≤ min(max m², 2 ln(o/α_min));
    // with α_min ≤ 0 the α skip never applies (the reference's ln is then +inf or NaN, which
    // f64::min ignores).
    // An opacity of 0 (sigmoid underflow) is culled whatever α_min: the record's zero opacity
    // is what marks a culled Gaussian.
    if !(v.opacity > 0.0) {
        return v;
    }
    var m2_max = u.max_mahalanobis_sq;
    if u.alpha_min > 0.0 {
        if !(v.opacity >= u.alpha_min) {
            return v;
        }
        m2_max = min(m2_max, 2.0 * log(v.opacity / u.alpha_min));
    }
    if !(m2_max >= 0.0) {
        return v;
    }
    v.extent = sqrt(m2_max * vec2f(v.cov.x, v.cov.z));
    v.m2_max = m2_max;
    if !(is_finite(v.extent.x) && is_finite(v.extent.y)) {
        return v;
    }
    v.ok = true;
    return v;
}
