// Rasterize forward (compiled after splat_common.wgsl): one 16×16 workgroup per tile, one thread
// per pixel, the tile's depth-sorted Gaussians fetched 256 at a time into workgroup memory and
// composited front to back with the reference's rules (src/splat/reference/rasterize.rs).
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
var<workgroup> tile_range: vec2u;
var<workgroup> done_count: atomic<u32>;
var<workgroup> all_done: u32;

@compute @workgroup_size(16, 16)
fn rasterize(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    let tile_id = wid.y * u.tile_count.x + wid.x;
    let px = wid.xy * TILE + lid.xy;
    let inside = px.x < u.image_size.x && px.y < u.image_size.y;
    if li == 0u {
        tile_range = ranges[tile_id];
        atomicStore(&done_count, 0u);
        all_done = 0u;
    }
    let range = workgroupUniformLoad(&tile_range);
    let pixel = pixel_centre(px);

    var t = 1.0;
    var rgb = vec3f(0.0);
    var normal = vec3f(0.0);
    var depth_sum = 0.0;
    var last = range.x;
    var median = NO_MEDIAN;
    var median_depth = 0.0;
    var done = !inside;
    if done {
        atomicAdd(&done_count, 1u);
    }

    let batches = (range.y - range.x + BATCH - 1u) / BATCH;
    for (var b = 0u; b < batches; b++) {
        let start = range.x + b * BATCH;
        workgroupBarrier(); // everyone is through the previous batch
        let k = start + li;
        if k < range.y {
            let p = projected[tile_gaussians[k]];
            batch_a[li] = vec4f(p.mean2d, p.opacity, p.depth);
            batch_b[li] = vec4f(p.conic, p.normal.x);
            batch_c[li] = vec4f(p.color, p.normal.y);
            batch_nz[li] = p.normal.z;
        }
        workgroupBarrier();
        if !done {
            let count = min(BATCH, range.y - start);
            for (var j = 0u; j < count; j++) {
                let a = batch_a[j];
                let bb = batch_b[j];
                let e = evaluate(pixel, a.xy, bb.xyz, a.z, u);
                if !e.hit {
                    continue;
                }
                let t_next = t * (1.0 - e.alpha);
                if t_next < u.transmittance_min {
                    done = true;
                    break;
                }
                let c = batch_c[j];
                let w = e.alpha * t;
                rgb += w * c.xyz;
                normal += w * vec3f(bb.w, c.w, batch_nz[j]);
                depth_sum += w * a.w;
                if t > 0.5 {
                    median = start + j;
                    median_depth = a.w;
                }
                t = t_next;
                last = start + j + 1u;
            }
            if done {
                atomicAdd(&done_count, 1u);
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

    if inside {
        let idx = px.y * u.image_size.x + px.x;
        let alpha = 1.0 - t;
        let expected = select(0.0, depth_sum / alpha, last > range.x);
        out_rgba[idx] = vec4f(rgb + t * u.background, alpha);
        out_depth[idx] = vec2f(expected, median_depth);
        out_normal[idx] = vec4f(normal, 0.0);
        pixel_state[idx] = vec4u(bitcast<u32>(t), last, median, bitcast<u32>(expected));
    }
}
