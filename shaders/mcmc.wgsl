// 3DGS-MCMC per-step kernels on the flat scene buffers (src/splat/gpu/layout.rs): the opacity and
// scale regularizer gradients, and the noise on the means. CPU twin: src/train/mcmc_gpu.rs.

struct McmcUniforms {
    num_gaussians: u32,
    seed: u32,
    step: u32,
    _pad: u32,
    // λ_o / N and λ_Σ / (3N): gsplat's regularizers are means over Gaussians (and axes).
    opacity_reg_per_gaussian: f32,
    scale_reg_per_entry: f32,
    // lr_means · noise_lr (gsplat 5e5).
    noise_scale: f32,
    // The gate sigmoid(−k (o − t)): gsplat k = 100, t = 0.005.
    gate_sharpness: f32,
    gate_opacity: f32,
    _pad1: f32,
    _pad2: f32,
    _pad3: f32,
}

@group(0) @binding(0) var<storage, read> u: McmcUniforms;
@group(0) @binding(1) var<storage, read_write> means: array<f32>;
@group(0) @binding(2) var<storage, read> log_scales: array<f32>;
@group(0) @binding(3) var<storage, read> quats: array<f32>;
@group(0) @binding(4) var<storage, read> opacity_logits: array<f32>;
@group(0) @binding(5) var<storage, read_write> grad_log_scales: array<f32>;
@group(0) @binding(6) var<storage, read_write> grad_opacity_logits: array<f32>;

fn gaussian_index(gid: vec3u, nwg: vec3u) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// By bits, so that no compiler can fold `x != x` away.
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

// PCG-RXS-M-XS 32-bit hash (Jarzynski & Olano 2020), the CPU twin is `pcg_hash`.
fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// Uniform in (0, 1): 24 bits, offset by half a step so that log() never sees 0.
fn uniform01(h: u32) -> f32 {
    return (f32(h >> 8u) + 0.5) * (1.0 / 16777216.0);
}

// Standard normal for (seed, step, entry) by Box–Muller on two hashes.
fn normal_sample(entry: u32) -> f32 {
    let base = pcg_hash(u.seed ^ pcg_hash(u.step ^ pcg_hash(entry)));
    let u1 = uniform01(base);
    let u2 = uniform01(pcg_hash(base));
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

@compute @workgroup_size(256)
fn add_regularizer_grads(@builtin(global_invocation_id) gid: vec3u,
                         @builtin(num_workgroups) nwg: vec3u) {
    let i = gaussian_index(gid, nwg);
    if (i >= u.num_gaussians) {
        return;
    }
    let o = sigmoid(opacity_logits[i]);
    grad_opacity_logits[i] += u.opacity_reg_per_gaussian * o * (1.0 - o);
    for (var k = 0u; k < 3u; k++) {
        grad_log_scales[3u * i + k] += u.scale_reg_per_entry * exp(log_scales[3u * i + k]);
    }
}

@compute @workgroup_size(256)
fn perturb_means(@builtin(global_invocation_id) gid: vec3u,
                 @builtin(num_workgroups) nwg: vec3u) {
    let i = gaussian_index(gid, nwg);
    if (i >= u.num_gaussians) {
        return;
    }
    // Only nearly transparent Gaussians move much: sigmoid(−k (o − t)).
    let o = sigmoid(opacity_logits[i]);
    let gate = sigmoid(-u.gate_sharpness * (o - u.gate_opacity));
    var q = vec4f(quats[4u * i], quats[4u * i + 1u], quats[4u * i + 2u], quats[4u * i + 3u]);
    let qn = length(q);
    if (!(qn > 0.0) || gate == 0.0) {
        return;
    }
    q = q / qn;
    let w = q.x;
    let x = q.y;
    let y = q.z;
    let z = q.w;
    // Rotation local → world, columns.
    let r = mat3x3f(
        vec3f(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        vec3f(2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        vec3f(2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    );
    let s = exp(vec3f(log_scales[3u * i], log_scales[3u * i + 1u], log_scales[3u * i + 2u]));
    let eps = vec3f(normal_sample(3u * i), normal_sample(3u * i + 1u), normal_sample(3u * i + 2u));
    // Σ ε = R S² Rᵀ ε (gsplat shapes the noise by the covariance itself).
    let noise = r * ((s * s) * (transpose(r) * eps)) * (gate * u.noise_scale);
    if (is_finite(noise.x) && is_finite(noise.y) && is_finite(noise.z)) {
        for (var k = 0u; k < 3u; k++) {
            means[3u * i + k] += noise[k];
        }
    }
}
