// Rasterize forward (compiled after splat_common.wgsl): one 8×1 workgroup per tile, one thread
// per two columns of the tile (x and x + 8, ROWS = 16 pixels each, below), the tile's
// depth-sorted Gaussians fetched 256 at a time into workgroup memory (with their half-row
// masks, splat_common.wgsl) and composited front to back with the reference's rules
// (src/splat/reference/rasterize.rs). Threads of pixels outside the image still load batches;
// the workgroup leaves as soon as every pixel is done (shared counter read back through
// workgroupUniformLoad).
//
// The 32 pixels' accumulators are 32 named variables (p0 … p15 in column x, q0 … q15 in x + 8)
// and `composite` is called once per pixel, written out: lavapipe keeps a private array indexed
// in a loop (`px[r]`) in memory, one gather or scatter per field access and lane, where named
// variables stay in registers. That, and reading the render constants once per invocation
// (`Cuts`) instead of per pixel, halved the kernel's time on nerf-chair at 67k Gaussians
// (README, renderer section). Lavapipe also reads workgroup memory lane by lane (a SIMD row of
// 8 lanes is one subgroup), so the batch record loads of each Gaussian cost as much as
// compositing 8 pixels: 32 pixels per invocation, one subgroup per tile, share them (8 → 16
// pixels: 1.05×, 16 → 32: 1.15× on the same scene). This shape suits CPU adapters; a hardware
// GPU would want more invocations per tile.

@group(0) @binding(0) var<storage, read> projected: array<Projected>;
@group(0) @binding(1) var<storage, read> u: RenderUniforms;
@group(0) @binding(2) var<storage, read> ranges: array<vec2u>;
@group(0) @binding(3) var<storage, read> tile_gaussians: array<u32>;
@group(0) @binding(4) var<storage, read_write> out_rgba: array<vec4f>;
@group(0) @binding(5) var<storage, read_write> out_depth: array<vec2f>;
@group(0) @binding(6) var<storage, read_write> out_normal: array<vec4f>;
// Per pixel for the backward: (bits of final T, sorted index one past the last contributor,
// sorted index of the median Gaussian or 0xffffffff, bits of the expected depth).
@group(0) @binding(7) var<storage, read_write> pixel_state: array<vec4u>;

const BATCH: u32 = 256u;
const NO_MEDIAN: u32 = 0xffffffffu;

// 13 f32 per Gaussian (13 KiB per batch): (mean2d, opacity, depth), (conic, normal.x),
// (colour, normal.y), normal.z.
var<workgroup> batch_a: array<vec4f, BATCH>;
var<workgroup> batch_b: array<vec4f, BATCH>;
var<workgroup> batch_c: array<vec4f, BATCH>;
var<workgroup> batch_nz: array<f32, BATCH>;
// half_row_mask of each batch Gaussian in this tile.
var<workgroup> batch_rows: array<u32, BATCH>;
var<workgroup> tile_range: vec2u;
var<workgroup> done_count: atomic<u32>;
var<workgroup> all_done: u32;

// Each invocation composites the ROWS pixels of two columns of the tile, x and x + 8 (an 8 × 1
// workgroup), so each batch record read from workgroup memory serves 2·ROWS pixels.
const ROWS: u32 = 16u;
const THREADS: u32 = 8u; // TILE * TILE / (2 · ROWS)
// Bits 0, 2, …, 2(ROWS − 1): the rows of the left half-rows in a half_row_mask (shifted by one:
// the right ones).
const ROW_BITS: u32 = 0x55555555u;

struct PixelAcc {
    t: f32,
    rgb: vec3f,
    normal: vec3f,
    depth_sum: f32,
    last: u32,
    median: u32,
    median_depth: f32,
    done: bool,
}

// One batch Gaussian as the batch_* arrays hold it.
struct Rec {
    a: vec4f,
    b: vec4f,
    c: vec4f,
    nz: f32,
}

// Composites batch Gaussian `g` (sorted index k) at one pixel centre, the reference's rules: 1
// when the pixel stops here (the Gaussian would bring T below transmittance_min), else 0.
fn composite(s: ptr<function, PixelAcc>, pixel: vec2f, g: Rec, k: u32, q: Cuts) -> u32 {
    if (*s).done {
        return 0u;
    }
    let a = g.a;
    let e = evaluate(pixel, a.xy, g.b.xyz, a.z, q);
    if !e.hit {
        return 0u;
    }
    let alpha = e.alpha;
    let t = (*s).t;
    let t_next = t * (1.0 - alpha);
    if t_next < q.t_min {
        (*s).done = true;
        return 1u;
    }
    let w = alpha * t;
    (*s).rgb += w * g.c.xyz;
    (*s).normal += w * vec3f(g.b.w, g.c.w, g.nz);
    (*s).depth_sum += w * a.w;
    if t > 0.5 {
        (*s).median = k;
        (*s).median_depth = a.w;
    }
    (*s).t = t_next;
    (*s).last = k + 1u;
    return 0u;
}

// A pixel's start state; pixels outside the image start done.
fn init_px(inside: bool, first: u32) -> PixelAcc {
    return PixelAcc(1.0, vec3f(0.0), vec3f(0.0), 0.0, first, NO_MEDIAN, 0.0, !inside);
}

// Writes a pixel's images and its state for the backward (pixels inside the image only).
fn store_px(s: PixelAcc, x: u32, y: u32, first: u32) {
    if x < u.image_size.x && y < u.image_size.y {
        let idx = y * u.image_size.x + x;
        let alpha = 1.0 - s.t;
        let expected = select(0.0, s.depth_sum / alpha, s.last > first);
        out_rgba[idx] = vec4f(s.rgb + s.t * u.background, alpha);
        out_depth[idx] = vec2f(expected, s.median_depth);
        out_normal[idx] = vec4f(s.normal, 0.0);
        pixel_state[idx] = vec4u(bitcast<u32>(s.t), s.last, s.median, bitcast<u32>(expected));
    }
}

@compute @workgroup_size(8, 1)
fn rasterize(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    let tile_id = wid.y * u.tile_count.x + wid.x;
    let px_x = wid.x * TILE + lid.x;
    let px_y0 = wid.y * TILE;
    if li == 0u {
        tile_range = ranges[tile_id];
        atomicStore(&done_count, 0u);
        all_done = 0u;
    }
    let range = workgroupUniformLoad(&tile_range);
    let q = cuts(u);
    let size = u.image_size;
    let inx = px_x < size.x;
    let inx1 = px_x + 8u < size.x;
    var p0 = init_px(inx && px_y0 + 0u < size.y, range.x);
    var p1 = init_px(inx && px_y0 + 1u < size.y, range.x);
    var p2 = init_px(inx && px_y0 + 2u < size.y, range.x);
    var p3 = init_px(inx && px_y0 + 3u < size.y, range.x);
    var p4 = init_px(inx && px_y0 + 4u < size.y, range.x);
    var p5 = init_px(inx && px_y0 + 5u < size.y, range.x);
    var p6 = init_px(inx && px_y0 + 6u < size.y, range.x);
    var p7 = init_px(inx && px_y0 + 7u < size.y, range.x);
    var p8 = init_px(inx && px_y0 + 8u < size.y, range.x);
    var p9 = init_px(inx && px_y0 + 9u < size.y, range.x);
    var p10 = init_px(inx && px_y0 + 10u < size.y, range.x);
    var p11 = init_px(inx && px_y0 + 11u < size.y, range.x);
    var p12 = init_px(inx && px_y0 + 12u < size.y, range.x);
    var p13 = init_px(inx && px_y0 + 13u < size.y, range.x);
    var p14 = init_px(inx && px_y0 + 14u < size.y, range.x);
    var p15 = init_px(inx && px_y0 + 15u < size.y, range.x);
    var q0 = init_px(inx1 && px_y0 + 0u < size.y, range.x);
    var q1 = init_px(inx1 && px_y0 + 1u < size.y, range.x);
    var q2 = init_px(inx1 && px_y0 + 2u < size.y, range.x);
    var q3 = init_px(inx1 && px_y0 + 3u < size.y, range.x);
    var q4 = init_px(inx1 && px_y0 + 4u < size.y, range.x);
    var q5 = init_px(inx1 && px_y0 + 5u < size.y, range.x);
    var q6 = init_px(inx1 && px_y0 + 6u < size.y, range.x);
    var q7 = init_px(inx1 && px_y0 + 7u < size.y, range.x);
    var q8 = init_px(inx1 && px_y0 + 8u < size.y, range.x);
    var q9 = init_px(inx1 && px_y0 + 9u < size.y, range.x);
    var q10 = init_px(inx1 && px_y0 + 10u < size.y, range.x);
    var q11 = init_px(inx1 && px_y0 + 11u < size.y, range.x);
    var q12 = init_px(inx1 && px_y0 + 12u < size.y, range.x);
    var q13 = init_px(inx1 && px_y0 + 13u < size.y, range.x);
    var q14 = init_px(inx1 && px_y0 + 14u < size.y, range.x);
    var q15 = init_px(inx1 && px_y0 + 15u < size.y, range.x);
    var pending = u32(!p0.done) + u32(!p1.done) + u32(!p2.done) + u32(!p3.done)
        + u32(!p4.done) + u32(!p5.done) + u32(!p6.done) + u32(!p7.done)
        + u32(!p8.done) + u32(!p9.done) + u32(!p10.done) + u32(!p11.done)
        + u32(!p12.done) + u32(!p13.done) + u32(!p14.done) + u32(!p15.done)
        + u32(!q0.done) + u32(!q1.done) + u32(!q2.done) + u32(!q3.done)
        + u32(!q4.done) + u32(!q5.done) + u32(!q6.done) + u32(!q7.done)
        + u32(!q8.done) + u32(!q9.done) + u32(!q10.done) + u32(!q11.done)
        + u32(!q12.done) + u32(!q13.done) + u32(!q14.done) + u32(!q15.done);
    atomicAdd(&done_count, 2u * ROWS - pending);
    // Pixel centres (pixel_centre): row r's is (fx, fy + r), exact in f32.
    let fx = f32(px_x) + 0.5;
    let fx1 = fx + 8.0;
    let fy = f32(px_y0) + 0.5;

    let batches = (range.y - range.x + BATCH - 1u) / BATCH;
    for (var b = 0u; b < batches; b++) {
        let start = range.x + b * BATCH;
        workgroupBarrier(); // everyone is through the previous batch
        for (var slot = li; slot < BATCH; slot += THREADS) {
            let k = start + slot;
            if k < range.y {
                let p = projected[tile_gaussians[k]];
                batch_a[slot] = vec4f(p.mean2d, p.opacity, p.depth);
                batch_b[slot] = vec4f(p.conic, p.normal.x);
                batch_c[slot] = vec4f(p.color, p.normal.y);
                batch_nz[slot] = p.normal.z;
                batch_rows[slot] = half_row_mask(p, wid.xy, tile_m2_bound(p));
            }
        }
        workgroupBarrier();
        if pending > 0u {
            let before = pending;
            let count = min(BATCH, range.y - start);
            // The half-row bits of this invocation's two columns (row r at bit 2r).
            for (var j = 0u; j < count; j++) {
                let bits = batch_rows[j];
                let rows = bits & ROW_BITS;
                let rows1 = (bits >> 1u) & ROW_BITS;
                if (rows | rows1) == 0u {
                    continue;
                }
                let g = Rec(batch_a[j], batch_b[j], batch_c[j], batch_nz[j]);
                let k = start + j;
                var fin = 0u;
                if (rows & 0x00000001u) != 0u {
                    fin += composite(&p0, vec2f(fx, fy + 0.0), g, k, q);
                }
                if (rows & 0x00000004u) != 0u {
                    fin += composite(&p1, vec2f(fx, fy + 1.0), g, k, q);
                }
                if (rows & 0x00000010u) != 0u {
                    fin += composite(&p2, vec2f(fx, fy + 2.0), g, k, q);
                }
                if (rows & 0x00000040u) != 0u {
                    fin += composite(&p3, vec2f(fx, fy + 3.0), g, k, q);
                }
                if (rows & 0x00000100u) != 0u {
                    fin += composite(&p4, vec2f(fx, fy + 4.0), g, k, q);
                }
                if (rows & 0x00000400u) != 0u {
                    fin += composite(&p5, vec2f(fx, fy + 5.0), g, k, q);
                }
                if (rows & 0x00001000u) != 0u {
                    fin += composite(&p6, vec2f(fx, fy + 6.0), g, k, q);
                }
                if (rows & 0x00004000u) != 0u {
                    fin += composite(&p7, vec2f(fx, fy + 7.0), g, k, q);
                }
                if (rows & 0x00010000u) != 0u {
                    fin += composite(&p8, vec2f(fx, fy + 8.0), g, k, q);
                }
                if (rows & 0x00040000u) != 0u {
                    fin += composite(&p9, vec2f(fx, fy + 9.0), g, k, q);
                }
                if (rows & 0x00100000u) != 0u {
                    fin += composite(&p10, vec2f(fx, fy + 10.0), g, k, q);
                }
                if (rows & 0x00400000u) != 0u {
                    fin += composite(&p11, vec2f(fx, fy + 11.0), g, k, q);
                }
                if (rows & 0x01000000u) != 0u {
                    fin += composite(&p12, vec2f(fx, fy + 12.0), g, k, q);
                }
                if (rows & 0x04000000u) != 0u {
                    fin += composite(&p13, vec2f(fx, fy + 13.0), g, k, q);
                }
                if (rows & 0x10000000u) != 0u {
                    fin += composite(&p14, vec2f(fx, fy + 14.0), g, k, q);
                }
                if (rows & 0x40000000u) != 0u {
                    fin += composite(&p15, vec2f(fx, fy + 15.0), g, k, q);
                }
                if (rows1 & 0x00000001u) != 0u {
                    fin += composite(&q0, vec2f(fx1, fy + 0.0), g, k, q);
                }
                if (rows1 & 0x00000004u) != 0u {
                    fin += composite(&q1, vec2f(fx1, fy + 1.0), g, k, q);
                }
                if (rows1 & 0x00000010u) != 0u {
                    fin += composite(&q2, vec2f(fx1, fy + 2.0), g, k, q);
                }
                if (rows1 & 0x00000040u) != 0u {
                    fin += composite(&q3, vec2f(fx1, fy + 3.0), g, k, q);
                }
                if (rows1 & 0x00000100u) != 0u {
                    fin += composite(&q4, vec2f(fx1, fy + 4.0), g, k, q);
                }
                if (rows1 & 0x00000400u) != 0u {
                    fin += composite(&q5, vec2f(fx1, fy + 5.0), g, k, q);
                }
                if (rows1 & 0x00001000u) != 0u {
                    fin += composite(&q6, vec2f(fx1, fy + 6.0), g, k, q);
                }
                if (rows1 & 0x00004000u) != 0u {
                    fin += composite(&q7, vec2f(fx1, fy + 7.0), g, k, q);
                }
                if (rows1 & 0x00010000u) != 0u {
                    fin += composite(&q8, vec2f(fx1, fy + 8.0), g, k, q);
                }
                if (rows1 & 0x00040000u) != 0u {
                    fin += composite(&q9, vec2f(fx1, fy + 9.0), g, k, q);
                }
                if (rows1 & 0x00100000u) != 0u {
                    fin += composite(&q10, vec2f(fx1, fy + 10.0), g, k, q);
                }
                if (rows1 & 0x00400000u) != 0u {
                    fin += composite(&q11, vec2f(fx1, fy + 11.0), g, k, q);
                }
                if (rows1 & 0x01000000u) != 0u {
                    fin += composite(&q12, vec2f(fx1, fy + 12.0), g, k, q);
                }
                if (rows1 & 0x04000000u) != 0u {
                    fin += composite(&q13, vec2f(fx1, fy + 13.0), g, k, q);
                }
                if (rows1 & 0x10000000u) != 0u {
                    fin += composite(&q14, vec2f(fx1, fy + 14.0), g, k, q);
                }
                if (rows1 & 0x40000000u) != 0u {
                    fin += composite(&q15, vec2f(fx1, fy + 15.0), g, k, q);
                }
                pending -= fin;
                if pending == 0u {
                    break;
                }
            }
            if pending < before {
                atomicAdd(&done_count, before - pending);
            }
        }
        workgroupBarrier();
        if li == 0u {
            all_done = atomicLoad(&done_count);
        }
        if workgroupUniformLoad(&all_done) == TILE * TILE {
            break;
        }
    }
    store_px(p0, px_x, px_y0 + 0u, range.x);
    store_px(p1, px_x, px_y0 + 1u, range.x);
    store_px(p2, px_x, px_y0 + 2u, range.x);
    store_px(p3, px_x, px_y0 + 3u, range.x);
    store_px(p4, px_x, px_y0 + 4u, range.x);
    store_px(p5, px_x, px_y0 + 5u, range.x);
    store_px(p6, px_x, px_y0 + 6u, range.x);
    store_px(p7, px_x, px_y0 + 7u, range.x);
    store_px(p8, px_x, px_y0 + 8u, range.x);
    store_px(p9, px_x, px_y0 + 9u, range.x);
    store_px(p10, px_x, px_y0 + 10u, range.x);
    store_px(p11, px_x, px_y0 + 11u, range.x);
    store_px(p12, px_x, px_y0 + 12u, range.x);
    store_px(p13, px_x, px_y0 + 13u, range.x);
    store_px(p14, px_x, px_y0 + 14u, range.x);
    store_px(p15, px_x, px_y0 + 15u, range.x);
    store_px(q0, px_x + 8u, px_y0 + 0u, range.x);
    store_px(q1, px_x + 8u, px_y0 + 1u, range.x);
    store_px(q2, px_x + 8u, px_y0 + 2u, range.x);
    store_px(q3, px_x + 8u, px_y0 + 3u, range.x);
    store_px(q4, px_x + 8u, px_y0 + 4u, range.x);
    store_px(q5, px_x + 8u, px_y0 + 5u, range.x);
    store_px(q6, px_x + 8u, px_y0 + 6u, range.x);
    store_px(q7, px_x + 8u, px_y0 + 7u, range.x);
    store_px(q8, px_x + 8u, px_y0 + 8u, range.x);
    store_px(q9, px_x + 8u, px_y0 + 9u, range.x);
    store_px(q10, px_x + 8u, px_y0 + 10u, range.x);
    store_px(q11, px_x + 8u, px_y0 + 11u, range.x);
    store_px(q12, px_x + 8u, px_y0 + 12u, range.x);
    store_px(q13, px_x + 8u, px_y0 + 13u, range.x);
    store_px(q14, px_x + 8u, px_y0 + 14u, range.x);
    store_px(q15, px_x + 8u, px_y0 + 15u, range.x);
}
