// Rasterize backward (compiled after splat_common.wgsl and two snippets from
// src/splat/gpu/raster.rs: an atomics variant declaring binding 8, the ProjectedGradsGpu
// accumulator, and `grad_add`; a sums variant, below): one 16×16 workgroup per tile, one thread
// per pixel, back to front from the pixel's last contributor (stored by the forward), gradients
// as src/splat/reference/backward.rs.
//
// Sums (`BackwardSums`): `acc_init()` once at the start, `acc_terms(j, live, terms)` with one
// pixel's terms of batch Gaussian j (every invocation calls it for every j, in uniform control
// flow), `acc_flush(li, count)` at the end of each batch of `count` Gaussians. Direct adds each
// nonzero term to the global accumulator at once; Subgroup first sums over the subgroup's
// lanes; Workgroup sums in workgroup memory (`acc_add`) and its flush adds each nonzero sum
// with one global atomic.
//
// Transmittance is reconstructed by division, T_i = T_{i+1} / (1 − α_i), with (1 − α_i) computed
// by the same code and from the same f32 inputs as the forward's multiplier, so each step
// undoes the forward's rounded product to within one rounding: the relative error after n
// steps is ≲ 2n ulp (≈ 3e-5 for n = 256), independent of how small T gets (α ≤ alpha_max < 1
// keeps the divisor ≥ 0.01). Replaying the forward would need every T_i stored or O(n²) work.

@group(0) @binding(0) var<storage, read> projected: array<Projected>;
@group(0) @binding(1) var<storage, read> u: RenderUniforms;
@group(0) @binding(2) var<storage, read> ranges: array<vec2u>;
@group(0) @binding(3) var<storage, read> tile_gaussians: array<u32>;
@group(0) @binding(4) var<storage, read> pixel_state: array<vec4u>;
@group(0) @binding(5) var<storage, read> cot_rgba: array<vec4f>;
@group(0) @binding(6) var<storage, read> cot_depth: array<vec2f>;
@group(0) @binding(7) var<storage, read> cot_normal: array<vec4f>;

// 128, not 256: batch data (7 KiB) and `acc` (6.5 KiB) stay under WebGPU's 16 KiB default.
const BATCH: u32 = 128u;
const ACC_FIELDS: u32 = 13u;
const ACC_LEN: u32 = 1664u; // BATCH * ACC_FIELDS
// layout::proj_grad::STRIDE; the field order is `Terms`'.
const G_STRIDE: u32 = 16u;

var<workgroup> batch_a: array<vec4f, BATCH>;
var<workgroup> batch_b: array<vec4f, BATCH>;
var<workgroup> batch_c: array<vec4f, BATCH>;
var<workgroup> batch_nz: array<f32, BATCH>;
var<workgroup> batch_id: array<u32, BATCH>;
var<workgroup> tile_range: vec2u;
var<workgroup> max_last: atomic<u32>;
var<workgroup> tile_end: u32;

// The 13 terms of one (pixel, Gaussian) pair in layout::proj_grad order: a = mean2d.xy,
// conic.xy; b = conic.z, opacity, colour.xy; c = colour.z, normal.xyz; d = depth.
struct Terms {
    a: vec4f,
    b: vec4f,
    c: vec4f,
    d: f32,
}

fn term(t: Terms, field: u32) -> f32 {
    switch field / 4u {
        case 0u: {
            return t.a[field % 4u];
        }
        case 1u: {
            return t.b[field % 4u];
        }
        case 2u: {
            return t.c[field % 4u];
        }
        default: {
            return t.d;
        }
    }
}

// Adds the nonzero terms of batch Gaussian `j` with `acc_add` (field index j·13 + field).
fn add_nonzero_terms(j: u32, t: Terms) {
    for (var field = 0u; field < ACC_FIELDS; field++) {
        let v = term(t, field);
        if v != 0.0 {
            acc_add(j * ACC_FIELDS + field, v);
        }
    }
}

@compute @workgroup_size(16, 16)
fn rasterize_backward(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    let tile_id = wid.y * u.tile_count.x + wid.x;
    let px = wid.xy * TILE + lid.xy;
    let inside = px.x < u.image_size.x && px.y < u.image_size.y;
    if li == 0u {
        tile_range = ranges[tile_id];
        atomicStore(&max_last, 0u);
    }
    let range = workgroupUniformLoad(&tile_range);
    acc_init();
    let pixel = pixel_centre(px);
    let idx = px.y * u.image_size.x + px.x;

    var t = 1.0;
    var last = range.x;
    var median = 0xffffffffu;
    var g_rgb = vec3f(0.0);
    var g_normal = vec3f(0.0);
    var g_median = 0.0;
    var g_depth_sum = 0.0;
    var g_alpha = 0.0;
    var suffix = 0.0;
    if inside {
        let s = pixel_state[idx];
        t = bitcast<f32>(s.x);
        last = s.y;
        median = s.z;
        let expected = bitcast<f32>(s.w);
        g_rgb = cot_rgba[idx].xyz;
        g_normal = cot_normal[idx].xyz;
        let cd = cot_depth[idx];
        g_median = cd.y;
        // Expected depth D/A split into D = Σ wz (cotangent g_ED/A) and A (g_A − g_ED·D/A²).
        let alpha = 1.0 - t;
        if last > range.x {
            g_depth_sum = cd.x / alpha;
            g_alpha = cot_rgba[idx].w - cd.x * expected / alpha;
        }
        suffix = t * dot(g_rgb, u.background);
    }
    atomicMax(&max_last, last);
    workgroupBarrier();
    if li == 0u {
        tile_end = atomicLoad(&max_last);
    }
    let end = max(workgroupUniformLoad(&tile_end), range.x);

    let batches = (end - range.x + BATCH - 1u) / BATCH;
    for (var b = 0u; b < batches; b++) {
        let start = range.x + (batches - 1u - b) * BATCH;
        workgroupBarrier();
        let k = start + li;
        if li < BATCH && k < end {
            let g = tile_gaussians[k];
            let p = projected[g];
            batch_a[li] = vec4f(p.mean2d, p.opacity, p.depth);
            batch_b[li] = vec4f(p.conic, p.normal.x);
            batch_c[li] = vec4f(p.color, p.normal.y);
            batch_nz[li] = p.normal.z;
            batch_id[li] = g;
        }
        workgroupBarrier();
        let count = min(BATCH, end - start);
        for (var jj = 0u; jj < count; jj++) {
            let j = count - 1u - jj;
            let k = start + j;
            // No `continue` before `acc_terms`: the subgroup variant sums across lanes there,
            // so every lane reaches it on every j (control flow stays uniform).
            var terms = Terms(vec4f(0.0), vec4f(0.0), vec4f(0.0), 0.0);
            var live = false;
            if k < last {
                let a = batch_a[j];
                let bb = batch_b[j];
                let e = evaluate(pixel, a.xy, bb.xyz, a.z, u);
                if e.hit {
                    live = true;
                    let one_minus = 1.0 - e.alpha;
                    t = t / one_minus; // transmittance before this Gaussian
                    let c = batch_c[j];
                    let n = vec3f(bb.w, c.w, batch_nz[j]);
                    let w = e.alpha * t;
                    let f = dot(g_rgb, c.xyz) + g_alpha + g_depth_sum * a.w + dot(g_normal, n);
                    let g_a = t * f - suffix / one_minus;
                    suffix += w * f;
                    let g_color = w * g_rgb;
                    let g_n = w * g_normal;
                    terms.c = vec4f(g_color.z, g_n);
                    terms.d = w * g_depth_sum + select(0.0, g_median, k == median);
                    // α = o·exp(power), power = −½ dᵀ Q d, d = pixel − mean2d; a clamped α has
                    // no gradient to opacity, mean or conic.
                    if !e.clamped {
                        let g_power = g_a * e.alpha;
                        let d = e.d;
                        let q = bb.xyz;
                        terms.a = vec4f(
                            (q.x * d.x + q.y * d.y) * g_power,
                            (q.y * d.x + q.z * d.y) * g_power,
                            -0.5 * g_power * d.x * d.x,
                            -g_power * d.x * d.y, // G01 + G10
                        );
                        terms.b = vec4f(-0.5 * g_power * d.y * d.y, g_a * e.gauss, g_color.xy);
                    } else {
                        terms.b = vec4f(0.0, 0.0, g_color.xy);
                    }
                }
            }
            acc_terms(j, live, terms);
        }
        acc_flush(li, count);
    }
}
