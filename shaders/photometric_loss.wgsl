// The photometric loss (1 − λ)·L1 + λ·(1 − SSIM) and its gradient, in four separable passes over
// row-major images (pixel j·width + i), one thread per pixel, RGB in .xyz:
//   forward_h:  horizontal window sums of x, y, x², y², (x−y)² (and the pixel's L1) → stats
//   forward_v:  vertical sums → μ, σ², σ(x−y)² → SSIM per pixel, its partials (a, b, c), the
//               per-pixel loss contribution (reduced elsewhere)
//   backward_h: horizontal window sums of a, b, c → stats (reused)
//   backward_v: vertical sums → ∂L/∂x = ((1−λ)·sign(x−y) − λ·(w⋆a + 2x·w⋆b + 2(x−y)·w⋆c)) / M
// The SSIM is parametrized by the windowed difference d = x − y instead of the windowed product
// xy (σxy = (σx² + σy² − σd²)/2): then 1 − ssim = μd²/d1 + l·σd²/d2 (l = n1/d1 the luminance
// term, d2 = σx² + σy² + C2) has no 1 − (≈1) or large-minus-large cancellation in f32 when the
// images nearly agree, late in training. The CPU reference (train::loss) uses the product form.
// The 11-tap window is zero padded ("same" convolution, 3DGS conv2d padding = 5). Binding
// numbers are distinct across entry points so that each pass's auto layout stays small (≤ 8
// storage buffers, the WebGPU default).

const RADIUS: i32 = 5;

struct Params {
    width: u32,
    height: u32,
    lambda: f32,
    c1: f32,
    c2: f32,
    // 1 / (3 · width · height)
    inv_count: f32,
    _pad0: u32,
    _pad1: u32,
    // The 11 normalized 1-D weights, 4 per vec4.
    weights: array<vec4f, 3>,
}

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<storage, read> rendered: array<vec4f>;
@group(0) @binding(2) var<storage, read> target_rgba: array<vec4f>;
// Horizontal stats: s0 = (w∗x, w∗d².r), s1 = (w∗y, w∗d².g), s2 = (w∗x², w∗d².b),
// s3 = (w∗y², |x − y| summed over channels at the pixel itself). backward_h reuses s0..s2 for
// the horizontal sums of a, b, c.
@group(0) @binding(3) var<storage, read_write> s0: array<vec4f>;
@group(0) @binding(4) var<storage, read_write> s1: array<vec4f>;
@group(0) @binding(5) var<storage, read_write> s2: array<vec4f>;
@group(0) @binding(6) var<storage, read_write> s3: array<vec4f>;
// Per-pixel SSIM partials a = ∂ssim/∂μx, b = ∂ssim/∂(w∗x²), c = ∂ssim/∂(w∗d²), RGB (the
// other variables μy, w∗y² held fixed).
@group(0) @binding(7) var<storage, read_write> pa: array<vec4f>;
@group(0) @binding(8) var<storage, read_write> pb: array<vec4f>;
@group(0) @binding(9) var<storage, read_write> pc: array<vec4f>;
@group(0) @binding(10) var<storage, read_write> per_pixel: array<f32>;
@group(0) @binding(11) var<storage, read_write> grad_rgba: array<vec4f>;

fn weight(tap: i32) -> f32 {
    let k = u32(tap + RADIUS);
    return params.weights[k / 4u][k % 4u];
}

fn in_image(gid: vec3u) -> bool {
    return gid.x < params.width && gid.y < params.height;
}

@compute @workgroup_size(16, 16)
fn forward_h(@builtin(global_invocation_id) gid: vec3u) {
    if !in_image(gid) {
        return;
    }
    let row = gid.y * params.width;
    let i = i32(gid.x);
    var mu_x = vec3f(0.0);
    var mu_y = vec3f(0.0);
    var e_xx = vec3f(0.0);
    var e_yy = vec3f(0.0);
    var e_dd = vec3f(0.0);
    for (var tap = -RADIUS; tap <= RADIUS; tap++) {
        let ii = i + tap;
        if ii < 0 || ii >= i32(params.width) {
            continue;
        }
        let w = weight(tap);
        let x = rendered[row + u32(ii)].xyz;
        let y = target_rgba[row + u32(ii)].xyz;
        mu_x += w * x;
        mu_y += w * y;
        e_xx += w * x * x;
        e_yy += w * y * y;
        let d = x - y;
        e_dd += w * d * d;
    }
    let p = row + gid.x;
    let l1 = abs(rendered[p].xyz - target_rgba[p].xyz);
    s0[p] = vec4f(mu_x, e_dd.x);
    s1[p] = vec4f(mu_y, e_dd.y);
    s2[p] = vec4f(e_xx, e_dd.z);
    s3[p] = vec4f(e_yy, l1.x + l1.y + l1.z);
}

@compute @workgroup_size(16, 16)
fn forward_v(@builtin(global_invocation_id) gid: vec3u) {
    if !in_image(gid) {
        return;
    }
    let j = i32(gid.y);
    var v0 = vec4f(0.0);
    var v1 = vec4f(0.0);
    var v2 = vec4f(0.0);
    var v3 = vec3f(0.0);
    for (var tap = -RADIUS; tap <= RADIUS; tap++) {
        let jj = j + tap;
        if jj < 0 || jj >= i32(params.height) {
            continue;
        }
        let w = weight(tap);
        let q = u32(jj) * params.width + gid.x;
        v0 += w * s0[q];
        v1 += w * s1[q];
        v2 += w * s2[q];
        v3 += w * s3[q].xyz;
    }
    let mu_x = v0.xyz;
    let mu_y = v1.xyz;
    let mu_d = mu_x - mu_y;
    let s_xx = v2.xyz - mu_x * mu_x;
    let s_yy = v3 - mu_y * mu_y;
    let s_dd = vec3f(v0.w, v1.w, v2.w) - mu_d * mu_d;
    let n1 = 2.0 * mu_x * mu_y + params.c1;
    let d1 = mu_x * mu_x + mu_y * mu_y + params.c1;
    let d2 = s_xx + s_yy + params.c2;
    let lum = n1 / d1;
    // cs = n2/d2 with n2 = 2σxy + C2 = d2 − σd².
    let cs = (d2 - s_dd) / d2;
    let b = lum * s_dd / (d2 * d2);
    let c = -lum / d2;
    let a = 2.0 * (mu_y - mu_x * lum) / d1 * cs - 2.0 * mu_x * b - 2.0 * mu_d * c;
    let p = gid.y * params.width + gid.x;
    pa[p] = vec4f(a, 0.0);
    pb[p] = vec4f(b, 0.0);
    pc[p] = vec4f(c, 0.0);
    let one_minus_ssim = mu_d * mu_d / d1 + lum * s_dd / d2;
    per_pixel[p] = (1.0 - params.lambda) * s3[p].w
        + params.lambda * (one_minus_ssim.x + one_minus_ssim.y + one_minus_ssim.z);
}

@compute @workgroup_size(16, 16)
fn backward_h(@builtin(global_invocation_id) gid: vec3u) {
    if !in_image(gid) {
        return;
    }
    let row = gid.y * params.width;
    let i = i32(gid.x);
    var sa = vec3f(0.0);
    var sb = vec3f(0.0);
    var sc = vec3f(0.0);
    for (var tap = -RADIUS; tap <= RADIUS; tap++) {
        let ii = i + tap;
        if ii < 0 || ii >= i32(params.width) {
            continue;
        }
        let w = weight(tap);
        let q = row + u32(ii);
        sa += w * pa[q].xyz;
        sb += w * pb[q].xyz;
        sc += w * pc[q].xyz;
    }
    let p = row + gid.x;
    s0[p] = vec4f(sa, 0.0);
    s1[p] = vec4f(sb, 0.0);
    s2[p] = vec4f(sc, 0.0);
}

@compute @workgroup_size(16, 16)
fn backward_v(@builtin(global_invocation_id) gid: vec3u) {
    if !in_image(gid) {
        return;
    }
    let j = i32(gid.y);
    var wa = vec3f(0.0);
    var wb = vec3f(0.0);
    var wc = vec3f(0.0);
    for (var tap = -RADIUS; tap <= RADIUS; tap++) {
        let jj = j + tap;
        if jj < 0 || jj >= i32(params.height) {
            continue;
        }
        let w = weight(tap);
        let q = u32(jj) * params.width + gid.x;
        wa += w * s0[q].xyz;
        wb += w * s1[q].xyz;
        wc += w * s2[q].xyz;
    }
    let p = gid.y * params.width + gid.x;
    let x = rendered[p].xyz;
    let y = target_rgba[p].xyz;
    // sign() is 0 at x = y: the subgradient torch's abs uses.
    let d_ssim = wa + 2.0 * x * wb + 2.0 * (x - y) * wc;
    let g = ((1.0 - params.lambda) * sign(x - y) - params.lambda * d_ssim) * params.inv_count;
    grad_rgba[p] = vec4f(g, 0.0);
}
