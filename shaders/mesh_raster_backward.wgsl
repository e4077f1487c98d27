// Mesh rasterizer backward (after mesh_raster_common.wgsl and a `grad_add` snippet,
// src/mesh/raster/gpu.rs). `gather` (BackwardMode::TriangleGather): one thread per triangle gathers, over its pixel box, the pixels whose
// forward triangle id is its own (visibility fixed), in a fixed order and in registers:
//   c_k = Σ g_depth · b_k / (n·r)   (∂z/∂p_k = b_k n / (n·r)),   G = Σ g_normal
// (N is constant over the face, so its cotangents sum first). Then the corner gradients
// c_k n + ∂(G·N)/∂p_k are rotated to the world frame and added to the vertices: 9 atomics per
// visible triangle.

@group(0) @binding(5) var<storage, read> triangle_id: array<u32>;
@group(0) @binding(8) var<storage, read> grad_depth: array<f32>;
@group(0) @binding(9) var<storage, read> grad_normal: array<vec4f>;

fn add_corner(v: u32, g_cam: vec3f) {
    // Rᵀ g: world = transpose(cam_from_world rotation) · camera-frame gradient.
    let g = transpose(u.rotation) * g_cam;
    for (var c = 0u; c < 3u; c++) {
        if g[c] != 0.0 {
            grad_add(3u * v + c, g[c]);
        }
    }
}

@compute @workgroup_size(WG)
fn gather(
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
    var c = vec3f(0.0);
    var g_normal = vec3f(0.0);
    var seen = false;
    for (var j = b.y; j <= b.w; j++) {
        for (var i = b.x; i <= b.z; i++) {
            let p = u32(j) * u.image_size.x + u32(i);
            if triangle_id[p] != face {
                continue;
            }
            seen = true;
            let r = pixel_ray(u32(i), u32(j));
            let a = edge_functions(t, r);
            let bary = a / (a.x + a.y + a.z);
            c += bary * (grad_depth[p] / dot(n, r));
            g_normal += grad_normal[p].xyz;
        }
    }
    if seen {
        add_face(face, t, n, c, g_normal);
    }
}

// The corner gradients of a face from its depth sums c_k and normal cotangent sum G.
fn add_face(face: u32, t: Tri, n: vec3f, c: vec3f, g_normal: vec3f) {
    let length = sqrt(dot(n, n));
    let unit = n / length;
    let g_n = (g_normal - unit * dot(unit, g_normal)) / length;
    let e1 = t.p1 - t.p0;
    let e2 = t.p2 - t.p0;
    let g_e1 = cross(e2, g_n);
    let g_e2 = cross(g_n, e1);
    let base = 3u * face;
    add_corner(faces[base], c.x * n - g_e1 - g_e2);
    add_corner(faces[base + 1u], c.y * n + g_e1);
    add_corner(faces[base + 2u], c.z * n + g_e2);
}

// The per-pixel variant: one thread per pixel, its face's 9 corner terms straight to the
// atomics.
@compute @workgroup_size(WG)
fn scatter_pixels(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = thread_index(wid, nwg, lid);
    if p >= u.image_size.x * u.image_size.y {
        return;
    }
    let face = triangle_id[p];
    if face >= u.num_faces {
        return;
    }
    let t = load_tri(face);
    let n = tri_normal(t);
    let r = pixel_ray(p % u.image_size.x, p / u.image_size.x);
    let a = edge_functions(t, r);
    let c = a / (a.x + a.y + a.z) * (grad_depth[p] / dot(n, r));
    add_face(face, t, n, c, grad_normal[p].xyz);
}
