// Rasterize forward (compiled after splat_common.wgsl): one 16×2 workgroup per tile, one thread
// per 8 pixels of a column (ROWS, below), the tile's depth-sorted Gaussians fetched 256 at a
// time into workgroup memory (with their half-row masks, splat_common.wgsl) and composited
// front to back with the reference's rules (src/splat/reference/rasterize.rs).
// Threads of pixels outside the image still load batches; the workgroup leaves as soon as every
// pixel is done (shared counter read back through workgroupUniformLoad).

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

// Each invocation composites ROWS vertically adjacent pixels of one column (a 16 × 2
// workgroup per tile), so each batch record read from workgroup memory serves ROWS pixels.
const ROWS: u32 = 8u;
const THREADS: u32 = 32u; // TILE * TILE / ROWS
// Bits 0, 2, …, 2(ROWS − 1): the invocation's rows in a shifted half_row_mask.
const ROW_BITS: u32 = 0x5555u;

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

@compute @workgroup_size(16, 2)
fn rasterize(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    let tile_id = wid.y * u.tile_count.x + wid.x;
    let px_x = wid.x * TILE + lid.x;
    let px_y0 = wid.y * TILE + lid.y * ROWS;
    if li == 0u {
        tile_range = ranges[tile_id];
        atomicStore(&done_count, 0u);
        all_done = 0u;
    }
    let range = workgroupUniformLoad(&tile_range);

    var px: array<PixelAcc, ROWS>;
    var pending = 0u; // pixels of this invocation still compositing
    for (var r = 0u; r < ROWS; r++) {
        let inside = px_x < u.image_size.x && px_y0 + r < u.image_size.y;
        px[r] = PixelAcc(1.0, vec3f(0.0), vec3f(0.0), 0.0, range.x, NO_MEDIAN, 0.0, !inside);
        pending += u32(inside);
    }
    atomicAdd(&done_count, ROWS - pending);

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
            // This invocation's half-row bits (rows ROWS·lid.y + r at bit 2r).
            let row_shift = 2u * ROWS * lid.y + (lid.x >> 3u);
            for (var j = 0u; j < count; j++) {
                let rows = (batch_rows[j] >> row_shift) & ROW_BITS;
                if rows == 0u {
                    continue;
                }
                let a = batch_a[j];
                let bb = batch_b[j];
                for (var r = 0u; r < ROWS; r++) {
                    if px[r].done || (rows & (1u << (2u * r))) == 0u {
                        continue;
                    }
                    let pixel = pixel_centre(vec2u(px_x, px_y0 + r));
                    let e = evaluate(pixel, a.xy, bb.xyz, a.z, u);
                    if !e.hit {
                        continue;
                    }
                    var s = px[r];
                    let t_next = s.t * (1.0 - e.alpha);
                    if t_next < u.transmittance_min {
                        px[r].done = true;
                        pending -= 1u;
                        continue;
                    }
                    let c = batch_c[j];
                    let w = e.alpha * s.t;
                    s.rgb += w * c.xyz;
                    s.normal += w * vec3f(bb.w, c.w, batch_nz[j]);
                    s.depth_sum += w * a.w;
                    if s.t > 0.5 {
                        s.median = start + j;
                        s.median_depth = a.w;
                    }
                    s.t = t_next;
                    s.last = start + j + 1u;
                    px[r] = s;
                }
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

    for (var r = 0u; r < ROWS; r++) {
        let py = px_y0 + r;
        if px_x < u.image_size.x && py < u.image_size.y {
            let s = px[r];
            let idx = py * u.image_size.x + px_x;
            let alpha = 1.0 - s.t;
            let expected = select(0.0, s.depth_sum / alpha, s.last > range.x);
            out_rgba[idx] = vec4f(s.rgb + s.t * u.background, alpha);
            out_depth[idx] = vec2f(expected, s.median_depth);
            out_normal[idx] = vec4f(s.normal, 0.0);
            pixel_state[idx] = vec4u(bitcast<u32>(s.t), s.last, s.median, bitcast<u32>(expected));
        }
    }
}
