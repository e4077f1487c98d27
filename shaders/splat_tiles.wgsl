// Tile binning (compiled after splat_common.wgsl), driven from src/splat/gpu/tiles.rs:
//   depth_keys:   key = f32 bits of depth (> 0 for live Gaussians, so bits order like values;
//                 culled records are all zeros), value = Gaussian index; then a stable radix sort
//                 by depth gives the reference's front-to-back order, ties by index;
//   count_tiles:  tiles touched by each depth-sorted Gaussian (the tiles of its box that its
//                 ellipse reaches); then an exclusive prefix sum;
//   write_tiles:  (tile id, Gaussian index) per touched tile, at the Gaussian's scanned offset,
//                 so the list is in depth order; then a stable radix sort by tile id keeps depth
//                 order within each tile;
//   tile_ranges:  [start, end) of each tile's run in the sorted list (empty tiles stay [0, 0)).

struct BinParams {
    // Entries in this dispatch's list (Gaussians, or intersections for tile_ranges).
    len: u32,
}

@group(0) @binding(0) var<storage, read> projected: array<Projected>;
@group(0) @binding(1) var<storage, read> u: RenderUniforms;
@group(0) @binding(2) var<storage, read> bin: BinParams;
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> values: array<u32>;
@group(0) @binding(5) var<storage, read> sorted_gaussians: array<u32>;
@group(0) @binding(6) var<storage, read_write> counts: array<u32>;
@group(0) @binding(7) var<storage, read> offsets: array<u32>;
@group(0) @binding(8) var<storage, read> tile_keys: array<u32>;
@group(0) @binding(9) var<storage, read_write> ranges: array<vec2u>;

const WG: u32 = 256u;

fn flat_index(gid: vec3u, nwg: vec3u) -> u32 {
    return gid.x + gid.y * nwg.x * WG;
}

@compute @workgroup_size(256)
fn depth_keys(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let i = flat_index(gid, nwg);
    if i >= bin.len {
        return;
    }
    keys[i] = bitcast<u32>(projected[i].depth);
    values[i] = i;
}

// Tiles of the box `tile_rect` that the ellipse reaches (`tile_touched`), in row-major order.
// count_tiles and write_tiles run the same loop on the same record, so they agree.
@compute @workgroup_size(256)
fn count_tiles(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let s = flat_index(gid, nwg);
    if s >= bin.len {
        return;
    }
    let p = projected[sorted_gaussians[s]];
    let r = tile_rect(p, u.tile_count);
    let bound = tile_m2_bound(p);
    var n = 0u;
    for (var ty = r.y; ty < r.w; ty++) {
        for (var tx = r.x; tx < r.z; tx++) {
            if tile_touched(p, vec2u(tx, ty), u.image_size, bound) {
                n++;
            }
        }
    }
    counts[s] = n;
}

@compute @workgroup_size(256)
fn write_tiles(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let s = flat_index(gid, nwg);
    if s >= bin.len {
        return;
    }
    let g = sorted_gaussians[s];
    let p = projected[g];
    let r = tile_rect(p, u.tile_count);
    let bound = tile_m2_bound(p);
    var slot = offsets[s];
    for (var ty = r.y; ty < r.w; ty++) {
        for (var tx = r.x; tx < r.z; tx++) {
            if tile_touched(p, vec2u(tx, ty), u.image_size, bound) {
                keys[slot] = ty * u.tile_count.x + tx;
                values[slot] = g;
                slot++;
            }
        }
    }
}

@compute @workgroup_size(256)
fn tile_ranges(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) nwg: vec3u) {
    let k = flat_index(gid, nwg);
    if k >= bin.len {
        return;
    }
    let t = tile_keys[k];
    if k == 0u || tile_keys[k - 1u] != t {
        ranges[t].x = k;
    }
    if k + 1u == bin.len || tile_keys[k + 1u] != t {
        ranges[t].y = k + 1u;
    }
}
