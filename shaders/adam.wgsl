// One Adam step over a flat f32 parameter vector, in torch's formulation (which 3DGS and gsplat
// use): m ← β1·m + (1−β1)·g, v ← β2·v + (1−β2)·g², p ← p − step_size·m / (√v / √bc2 + ε), with
// step_size = lr / (1 − β1^t) and √bc2 = √(1 − β2^t) computed on the CPU in f64.
//
// Non-finite gradients are not skipped (the update proceeds and NaN spreads, as in torch) but
// reported in `flags`, which only grows until the caller clears it:
//   flags[0]: how many non-finite gradients were seen (wrapping);
//   flags[1]: ~t of the earliest step that saw one (0 = none);
//   flags[2]: ~i of the smallest index with a non-finite gradient at that step (0 = none).
// Storing complements lets a zero-filled buffer mean "none" and atomicMax find the minimum.
// Steps run as ordered dispatches, so while step t runs flags[1] holds either an earlier step
// (then t's indices are not recorded) or t or none.

const WG: u32 = 256u;

struct Params {
    step_size: f32,
    bc2_sqrt: f32,
    beta1: f32,
    beta2: f32,
    one_minus_beta1: f32,
    one_minus_beta2: f32,
    eps: f32,
    // Elements in this dispatch, the index of its first element in the whole vector, and t.
    len: u32,
    base: u32,
    step: u32,
    // Elements whose global index i has i % period >= head take step_size · tail_scale (SH: DC
    // and higher coefficients share one buffer but not one learning rate); period 0: no split.
    period: u32,
    head: u32,
    tail_scale: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<storage, read_write> values: array<f32>;
@group(0) @binding(2) var<storage, read> grads: array<f32>;
@group(0) @binding(3) var<storage, read_write> exp_avg: array<f32>;
@group(0) @binding(4) var<storage, read_write> exp_avg_sq: array<f32>;
@group(0) @binding(5) var<storage, read_write> flags: array<atomic<u32>, 3>;

// By the bits: WGSL lets compilers assume floats are finite, so `g != g` may fold away.
fn is_non_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

@compute @workgroup_size(256)
fn adam_step(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) groups: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = (wid.y * groups.x + wid.x) * WG + lid;
    if i >= params.len {
        return;
    }
    let g = grads[i];
    if is_non_finite(g) {
        atomicAdd(&flags[0], 1u);
        let step_key = ~params.step;
        let earlier = atomicMax(&flags[1], step_key);
        if earlier <= step_key {
            atomicMax(&flags[2], ~(params.base + i));
        }
    }
    let m0 = exp_avg[i];
    let v0 = exp_avg_sq[i];
    // A zero gradient on zero moments (SH coefficients above the degree in use, which 3DGS
    // steps like every other element): the update below would leave m, v and the parameter
    // bit for bit as they are (m = β1·0 + (1−β1)·0 = 0, p − step·0/(0 + ε) = p; ε > 0), so the
    // four accesses that would rewrite them are skipped (lavapipe pays per access).
    if g == 0.0 && m0 == 0.0 && v0 == 0.0 && params.eps > 0.0 {
        return;
    }
    let m = params.beta1 * m0 + params.one_minus_beta1 * g;
    let v = params.beta2 * v0 + params.one_minus_beta2 * g * g;
    exp_avg[i] = m;
    exp_avg_sq[i] = v;
    var step_size = params.step_size;
    if params.period > 0u && (params.base + i) % params.period >= params.head {
        step_size = step_size * params.tail_scale;
    }
    values[i] = values[i] - step_size * m / (sqrt(v) / params.bc2_sqrt + params.eps);
}
