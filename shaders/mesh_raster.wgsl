// Mesh rasterizer forward, after mesh_raster_common.wgsl and one visibility snippet
// (`visibility_update`, src/mesh/raster/gpu.rs): vertices to the camera frame, then one thread
// per triangle over its pixel box, each covered pixel offered to `visibility_update` with the
// hit's depth. The per-pixel resolve is mesh_raster_resolve.wgsl.

// Flat f32, 3 per vertex, world frame.
@group(0) @binding(3) var<storage, read> positions_world: array<f32>;

@compute @workgroup_size(WG)
fn transform_vertices(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let v = thread_index(wid, nwg, lid);
    if v >= u.num_vertices {
        return;
    }
    let x = vec3f(positions_world[3u * v], positions_world[3u * v + 1u], positions_world[3u * v + 2u]);
    verts_cam[v] = vec4f(u.rotation * x + u.translation, 0.0);
}

@compute @workgroup_size(WG)
fn rasterize(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let face = thread_index(wid, nwg, lid);
    if face >= u.num_faces {
        return;
    }
    let t = load_tri(face);
    let n = tri_normal(t);
    if dot(n, n) == 0.0 {
        return;
    }
    let b = pixel_box(t);
    for (var j = b.y; j <= b.w; j++) {
        for (var i = b.x; i <= b.z; i++) {
            let z = hit_depth(t, n, pixel_ray(u32(i), u32(j)));
            if z > 0.0 {
                visibility_update(u32(j) * u.image_size.x + u32(i), z, face);
            }
        }
    }
}
