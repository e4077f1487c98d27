// Rasterize backward (compiled after splat_common.wgsl and two snippets from
// src/splat/gpu/raster.rs: an atomics variant declaring binding 8, the ProjectedGradsGpu
// accumulator, and `grad_add`; a sums variant, below): one 8×1 workgroup per tile, one thread
// per two columns of the tile (x and x + 8, ROWS = 16 pixels each, below), back to front from
// each pixel's last contributor (stored by the forward), gradients as
// src/splat/reference/backward.rs; Gaussians whose half-row mask (splat_common.wgsl) misses all
// of an invocation's (subgroup's) pixels are skipped.
//
// Sums (`BackwardSums`): `acc_init()` once at the start, `acc_active_end(last)` once (the
// sorted index past which the invocation may skip Gaussians: its own `last`, or the subgroup's
// largest), `acc_any(b)` (b, or whether b holds on any lane of the subgroup), `acc_terms(j,
// live, terms)` with the invocation's pixels' summed terms of batch
// Gaussian j (every invocation calls it for every j below that end, in uniform control flow),
// `acc_flush(li, count)` at the end of each batch of `count` Gaussians. Direct adds each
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
// half_row_mask of each batch Gaussian in this tile.
var<workgroup> batch_rows: array<u32, BATCH>;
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
    let v = select(select(t.a, t.b, field >= 4u), t.c, field >= 8u);
    let i = field & 3u;
    let x = select(select(v.x, v.y, i == 1u), select(v.z, v.w, i == 3u), i >= 2u);
    return select(x, t.d, field >= 12u);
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

// Each invocation handles the ROWS pixels of two columns of the tile, x and x + 8 (an 8 × 1
// workgroup, one subgroup on lavapipe): a Gaussian usually reaches many of them, so their terms
// are summed in registers before `acc_terms`, which cuts the subgroup sums and global atomics
// per pixel by up to 2·ROWS, and each batch record read from workgroup memory serves 2·ROWS
// pixels. Both matter on lavapipe, which reduces a subgroup and reads workgroup memory lane by
// lane: on nerf-chair at 67k Gaussians this kernel got 1.15× faster from 8 to 16 pixels per
// invocation and 1.2× from 16 to 32 (a shape for CPU adapters; a hardware GPU would want more
// invocations per tile). The pixels' states are 32 named variables (p0 … p15 in column x,
// q0 … q15 in x + 8) with `pixel_terms` written out per pixel, not a private array indexed in
// a loop, which lavapipe keeps in memory (as in splat_rasterize.wgsl; 1.2×).
const ROWS: u32 = 16u;
const THREADS: u32 = 8u; // TILE * TILE / (2 · ROWS)
// Bits 0, 2, …, 2(ROWS − 1): the rows of the left half-rows in a half_row_mask (shifted by one:
// the right ones).
const ROW_BITS: u32 = 0x55555555u;

struct PixelGrad {
    t: f32,
    last: u32,
    median: u32,
    g_rgb: vec3f,
    g_normal: vec3f,
    g_median: f32,
    g_depth_sum: f32,
    g_alpha: f32,
    suffix: f32,
}

// A pixel's start state from the forward's pixel_state and the cotangents (pixels outside the
// image: no contributor, so nothing to do).
fn init_px(x: u32, y: u32, first: u32) -> PixelGrad {
    var s = PixelGrad(1.0, first, 0xffffffffu, vec3f(0.0), vec3f(0.0), 0.0, 0.0, 0.0, 0.0);
    if x < u.image_size.x && y < u.image_size.y {
        let idx = y * u.image_size.x + x;
        let st = pixel_state[idx];
        s.t = bitcast<f32>(st.x);
        s.last = st.y;
        s.median = st.z;
        let expected = bitcast<f32>(st.w);
        let cot = cot_rgba[idx];
        s.g_rgb = cot.xyz;
        s.g_normal = cot_normal[idx].xyz;
        let cd = cot_depth[idx];
        s.g_median = cd.y;
        // Expected depth D/A split into D = Σ wz (cotangent g_ED/A) and A (g_A − g_ED·D/A²).
        let alpha = 1.0 - s.t;
        if s.last > first {
            s.g_depth_sum = cd.x / alpha;
            s.g_alpha = cot.w - cd.x * expected / alpha;
        }
        s.suffix = s.t * dot(s.g_rgb, u.background);
    }
    return s;
}

// One batch Gaussian as the batch_* arrays hold it (normal n = (b.w, c.w, batch_nz)).
struct Rec {
    a: vec4f,
    b: vec4f,
    c: vec4f,
    n: vec3f,
}

// Adds the terms of batch Gaussian `g` (sorted index k) at one pixel centre to `terms` and steps
// the pixel's T and suffix back past it; whether it contributed there.
fn pixel_terms(s: ptr<function, PixelGrad>, terms: ptr<function, Terms>, pixel: vec2f, g: Rec,
               k: u32, q: Cuts) -> bool {
    if k >= (*s).last {
        return false;
    }
    let a = g.a;
    let c = g.c;
    let conic = g.b.xyz;
    let e = evaluate(pixel, a.xy, conic, a.z, q);
    if !e.hit {
        return false;
    }
    let alpha = e.alpha;
    let d = e.d;
    let one_minus = 1.0 - alpha;
    let t = (*s).t / one_minus; // transmittance before this Gaussian
    (*s).t = t;
    let w = alpha * t;
    let g_rgb = (*s).g_rgb;
    let g_normal = (*s).g_normal;
    let g_depth_sum = (*s).g_depth_sum;
    let f = dot(g_rgb, c.xyz) + (*s).g_alpha + g_depth_sum * a.w + dot(g_normal, g.n);
    let suffix = (*s).suffix;
    let g_a = t * f - suffix / one_minus;
    (*s).suffix = suffix + w * f;
    let g_color = w * g_rgb;
    let g_n = w * g_normal;
    (*terms).c += vec4f(g_color.z, g_n);
    (*terms).d += w * g_depth_sum + select(0.0, (*s).g_median, k == (*s).median);
    // α = o·exp(power), power = −½ dᵀ Q d, d = pixel − mean2d; a clamped α has no gradient to
    // opacity, mean or conic.
    if !e.clamped {
        let g_power = g_a * alpha;
        (*terms).a += vec4f(
            (conic.x * d.x + conic.y * d.y) * g_power,
            (conic.y * d.x + conic.z * d.y) * g_power,
            -0.5 * g_power * d.x * d.x,
            -g_power * d.x * d.y, // G01 + G10
        );
        (*terms).b += vec4f(-0.5 * g_power * d.y * d.y, g_a * e.gauss, g_color.xy);
    } else {
        (*terms).b += vec4f(0.0, 0.0, g_color.xy);
    }
    return true;
}

@compute @workgroup_size(8, 1)
fn rasterize_backward(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    let tile_id = wid.y * u.tile_count.x + wid.x;
    let px_x = wid.x * TILE + lid.x;
    let px_y0 = wid.y * TILE;
    if li == 0u {
        tile_range = ranges[tile_id];
        atomicStore(&max_last, 0u);
    }
    let range = workgroupUniformLoad(&tile_range);
    acc_init();
    let q = cuts(u);

    var p0 = init_px(px_x, px_y0 + 0u, range.x);
    var p1 = init_px(px_x, px_y0 + 1u, range.x);
    var p2 = init_px(px_x, px_y0 + 2u, range.x);
    var p3 = init_px(px_x, px_y0 + 3u, range.x);
    var p4 = init_px(px_x, px_y0 + 4u, range.x);
    var p5 = init_px(px_x, px_y0 + 5u, range.x);
    var p6 = init_px(px_x, px_y0 + 6u, range.x);
    var p7 = init_px(px_x, px_y0 + 7u, range.x);
    var p8 = init_px(px_x, px_y0 + 8u, range.x);
    var p9 = init_px(px_x, px_y0 + 9u, range.x);
    var p10 = init_px(px_x, px_y0 + 10u, range.x);
    var p11 = init_px(px_x, px_y0 + 11u, range.x);
    var p12 = init_px(px_x, px_y0 + 12u, range.x);
    var p13 = init_px(px_x, px_y0 + 13u, range.x);
    var p14 = init_px(px_x, px_y0 + 14u, range.x);
    var p15 = init_px(px_x, px_y0 + 15u, range.x);
    var q0 = init_px(px_x + 8u, px_y0 + 0u, range.x);
    var q1 = init_px(px_x + 8u, px_y0 + 1u, range.x);
    var q2 = init_px(px_x + 8u, px_y0 + 2u, range.x);
    var q3 = init_px(px_x + 8u, px_y0 + 3u, range.x);
    var q4 = init_px(px_x + 8u, px_y0 + 4u, range.x);
    var q5 = init_px(px_x + 8u, px_y0 + 5u, range.x);
    var q6 = init_px(px_x + 8u, px_y0 + 6u, range.x);
    var q7 = init_px(px_x + 8u, px_y0 + 7u, range.x);
    var q8 = init_px(px_x + 8u, px_y0 + 8u, range.x);
    var q9 = init_px(px_x + 8u, px_y0 + 9u, range.x);
    var q10 = init_px(px_x + 8u, px_y0 + 10u, range.x);
    var q11 = init_px(px_x + 8u, px_y0 + 11u, range.x);
    var q12 = init_px(px_x + 8u, px_y0 + 12u, range.x);
    var q13 = init_px(px_x + 8u, px_y0 + 13u, range.x);
    var q14 = init_px(px_x + 8u, px_y0 + 14u, range.x);
    var q15 = init_px(px_x + 8u, px_y0 + 15u, range.x);
    var thread_last = max(p0.last, q0.last);
    thread_last = max(thread_last, max(p1.last, q1.last));
    thread_last = max(thread_last, max(p2.last, q2.last));
    thread_last = max(thread_last, max(p3.last, q3.last));
    thread_last = max(thread_last, max(p4.last, q4.last));
    thread_last = max(thread_last, max(p5.last, q5.last));
    thread_last = max(thread_last, max(p6.last, q6.last));
    thread_last = max(thread_last, max(p7.last, q7.last));
    thread_last = max(thread_last, max(p8.last, q8.last));
    thread_last = max(thread_last, max(p9.last, q9.last));
    thread_last = max(thread_last, max(p10.last, q10.last));
    thread_last = max(thread_last, max(p11.last, q11.last));
    thread_last = max(thread_last, max(p12.last, q12.last));
    thread_last = max(thread_last, max(p13.last, q13.last));
    thread_last = max(thread_last, max(p14.last, q14.last));
    thread_last = max(thread_last, max(p15.last, q15.last));
    // Past this sorted index no pixel of the invocation (subgroup variant: of its subgroup)
    // has a contributor left; uniform where the sums need it.
    let active_end = acc_active_end(thread_last);
    atomicMax(&max_last, thread_last);
    workgroupBarrier();
    if li == 0u {
        tile_end = atomicLoad(&max_last);
    }
    let end = max(workgroupUniformLoad(&tile_end), range.x);
    let fx = f32(px_x) + 0.5;
    let fx1 = fx + 8.0;
    let fy = f32(px_y0) + 0.5;

    let batches = (end - range.x + BATCH - 1u) / BATCH;
    for (var b = 0u; b < batches; b++) {
        let start = range.x + (batches - 1u - b) * BATCH;
        workgroupBarrier();
        for (var slot = li; slot < BATCH; slot += THREADS) {
            let k = start + slot;
            if k < end {
                let g = tile_gaussians[k];
                let p = projected[g];
                batch_a[slot] = vec4f(p.mean2d, p.opacity, p.depth);
                batch_b[slot] = vec4f(p.conic, p.normal.x);
                batch_c[slot] = vec4f(p.color, p.normal.y);
                batch_nz[slot] = p.normal.z;
                batch_id[slot] = g;
                batch_rows[slot] = half_row_mask(p, wid.xy, tile_m2_bound(p));
            }
        }
        workgroupBarrier();
        let count = min(BATCH, end - start);
        // The half-row bits of this invocation's two columns (row r at bit 2r), below.
        for (var jj = 0u; jj < count; jj++) {
            let j = count - 1u - jj;
            let k = start + j;
            if k >= active_end {
                continue; // uniform over the subgroup (acc_active_end)
            }
            let bits = batch_rows[j];
            let rows = bits & ROW_BITS;
            let rows1 = (bits >> 1u) & ROW_BITS;
            if !acc_any((rows | rows1) != 0u) {
                continue; // uniform over the subgroup (acc_any)
            }
            // No other `continue` before `acc_terms`: the subgroup variant sums across lanes
            // there, so every lane of the subgroup reaches it on every j.
            var terms = Terms(vec4f(0.0), vec4f(0.0), vec4f(0.0), 0.0);
            var live = false;
            if k < thread_last {
                let bb = batch_b[j];
                let c = batch_c[j];
                let g = Rec(batch_a[j], bb, c, vec3f(bb.w, c.w, batch_nz[j]));
                if (rows & 0x00000001u) != 0u {
                    live = pixel_terms(&p0, &terms, vec2f(fx, fy + 0.0), g, k, q) || live;
                }
                if (rows & 0x00000004u) != 0u {
                    live = pixel_terms(&p1, &terms, vec2f(fx, fy + 1.0), g, k, q) || live;
                }
                if (rows & 0x00000010u) != 0u {
                    live = pixel_terms(&p2, &terms, vec2f(fx, fy + 2.0), g, k, q) || live;
                }
                if (rows & 0x00000040u) != 0u {
                    live = pixel_terms(&p3, &terms, vec2f(fx, fy + 3.0), g, k, q) || live;
                }
                if (rows & 0x00000100u) != 0u {
                    live = pixel_terms(&p4, &terms, vec2f(fx, fy + 4.0), g, k, q) || live;
                }
                if (rows & 0x00000400u) != 0u {
                    live = pixel_terms(&p5, &terms, vec2f(fx, fy + 5.0), g, k, q) || live;
                }
                if (rows & 0x00001000u) != 0u {
                    live = pixel_terms(&p6, &terms, vec2f(fx, fy + 6.0), g, k, q) || live;
                }
                if (rows & 0x00004000u) != 0u {
                    live = pixel_terms(&p7, &terms, vec2f(fx, fy + 7.0), g, k, q) || live;
                }
                if (rows & 0x00010000u) != 0u {
                    live = pixel_terms(&p8, &terms, vec2f(fx, fy + 8.0), g, k, q) || live;
                }
                if (rows & 0x00040000u) != 0u {
                    live = pixel_terms(&p9, &terms, vec2f(fx, fy + 9.0), g, k, q) || live;
                }
                if (rows & 0x00100000u) != 0u {
                    live = pixel_terms(&p10, &terms, vec2f(fx, fy + 10.0), g, k, q) || live;
                }
                if (rows & 0x00400000u) != 0u {
                    live = pixel_terms(&p11, &terms, vec2f(fx, fy + 11.0), g, k, q) || live;
                }
                if (rows & 0x01000000u) != 0u {
                    live = pixel_terms(&p12, &terms, vec2f(fx, fy + 12.0), g, k, q) || live;
                }
                if (rows & 0x04000000u) != 0u {
                    live = pixel_terms(&p13, &terms, vec2f(fx, fy + 13.0), g, k, q) || live;
                }
                if (rows & 0x10000000u) != 0u {
                    live = pixel_terms(&p14, &terms, vec2f(fx, fy + 14.0), g, k, q) || live;
                }
                if (rows & 0x40000000u) != 0u {
                    live = pixel_terms(&p15, &terms, vec2f(fx, fy + 15.0), g, k, q) || live;
                }
                if (rows1 & 0x00000001u) != 0u {
                    live = pixel_terms(&q0, &terms, vec2f(fx1, fy + 0.0), g, k, q) || live;
                }
                if (rows1 & 0x00000004u) != 0u {
                    live = pixel_terms(&q1, &terms, vec2f(fx1, fy + 1.0), g, k, q) || live;
                }
                if (rows1 & 0x00000010u) != 0u {
                    live = pixel_terms(&q2, &terms, vec2f(fx1, fy + 2.0), g, k, q) || live;
                }
                if (rows1 & 0x00000040u) != 0u {
                    live = pixel_terms(&q3, &terms, vec2f(fx1, fy + 3.0), g, k, q) || live;
                }
                if (rows1 & 0x00000100u) != 0u {
                    live = pixel_terms(&q4, &terms, vec2f(fx1, fy + 4.0), g, k, q) || live;
                }
                if (rows1 & 0x00000400u) != 0u {
                    live = pixel_terms(&q5, &terms, vec2f(fx1, fy + 5.0), g, k, q) || live;
                }
                if (rows1 & 0x00001000u) != 0u {
                    live = pixel_terms(&q6, &terms, vec2f(fx1, fy + 6.0), g, k, q) || live;
                }
                if (rows1 & 0x00004000u) != 0u {
                    live = pixel_terms(&q7, &terms, vec2f(fx1, fy + 7.0), g, k, q) || live;
                }
                if (rows1 & 0x00010000u) != 0u {
                    live = pixel_terms(&q8, &terms, vec2f(fx1, fy + 8.0), g, k, q) || live;
                }
                if (rows1 & 0x00040000u) != 0u {
                    live = pixel_terms(&q9, &terms, vec2f(fx1, fy + 9.0), g, k, q) || live;
                }
                if (rows1 & 0x00100000u) != 0u {
                    live = pixel_terms(&q10, &terms, vec2f(fx1, fy + 10.0), g, k, q) || live;
                }
                if (rows1 & 0x00400000u) != 0u {
                    live = pixel_terms(&q11, &terms, vec2f(fx1, fy + 11.0), g, k, q) || live;
                }
                if (rows1 & 0x01000000u) != 0u {
                    live = pixel_terms(&q12, &terms, vec2f(fx1, fy + 12.0), g, k, q) || live;
                }
                if (rows1 & 0x04000000u) != 0u {
                    live = pixel_terms(&q13, &terms, vec2f(fx1, fy + 13.0), g, k, q) || live;
                }
                if (rows1 & 0x10000000u) != 0u {
                    live = pixel_terms(&q14, &terms, vec2f(fx1, fy + 14.0), g, k, q) || live;
                }
                if (rows1 & 0x40000000u) != 0u {
                    live = pixel_terms(&q15, &terms, vec2f(fx1, fy + 15.0), g, k, q) || live;
                }
            }
            acc_terms(j, live, terms);
        }
        acc_flush(li, count);
    }
}
