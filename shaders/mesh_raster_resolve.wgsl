// Mesh rasterizer forward, per pixel (after mesh_raster_common.wgsl): the visibility record to
// the output images. A record is two u32, (¬face, ¬depth bits) — the little-endian halves of the
// u64 key ¬(depth_bits << 32 | face) that the rasterize pass maximized (so the nearest depth,
// then the smaller face, wins); (0, 0) is a pixel no triangle reached.

@group(0) @binding(4) var<storage, read> visibility: array<vec2u>;
@group(0) @binding(5) var<storage, read_write> triangle_id: array<u32>;
@group(0) @binding(6) var<storage, read_write> depth: array<f32>;
@group(0) @binding(7) var<storage, read_write> normal: array<vec4f>;

@compute @workgroup_size(WG)
fn resolve(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = thread_index(wid, nwg, lid);
    if p >= u.image_size.x * u.image_size.y {
        return;
    }
    let record = visibility[p];
    // The two-pass path can leave a depth without a face if a recomputation differed: no hit.
    if record.x == 0u {
        triangle_id[p] = 0xffffffffu;
        depth[p] = 0.0;
        normal[p] = vec4f(0.0);
        return;
    }
    let face = ~record.x;
    triangle_id[p] = face;
    depth[p] = bitcast<f32>(~record.y);
    normal[p] = vec4f(normalize(tri_normal(load_tri(face))), 0.0);
}
