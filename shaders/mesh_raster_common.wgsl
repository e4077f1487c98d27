// Shared by the mesh rasterizer's kernels (prepended by src/mesh/raster/gpu.rs): the uniform
// block, the camera-frame vertices and faces, and the per-pixel rule of src/mesh/raster/mod.rs
// (edge functions, ray–plane depth, pixel boxes) in f32, the same formulas as the f64 reference
// in src/mesh/raster/reference.rs.

const WG: u32 = 64u;

struct MeshUniforms {
    rotation: mat3x3f,          // cam_from_world rotation, column-major
    translation: vec3f, near: f32,
    focal: vec2f, principal: vec2f,
    image_size: vec2u, num_vertices: u32, num_faces: u32,
    far: f32, _pad0: u32, _pad1: u32, _pad2: u32,
}

@group(0) @binding(0) var<storage, read> u: MeshUniforms;
// Flat u32, 3 per face.
@group(0) @binding(1) var<storage, read> faces: array<u32>;
// Camera-frame positions, xyz (w unused); written by `transform_vertices`.
@group(0) @binding(2) var<storage, read_write> verts_cam: array<vec4f>;

fn thread_index(wid: vec3u, nwg: vec3u, lid: u32) -> u32 {
    return (wid.x + wid.y * nwg.x) * WG + lid;
}

struct Tri {
    p0: vec3f, p1: vec3f, p2: vec3f,
}

fn load_tri(face: u32) -> Tri {
    let b = 3u * face;
    return Tri(verts_cam[faces[b]].xyz, verts_cam[faces[b + 1u]].xyz, verts_cam[faces[b + 2u]].xyz);
}

fn tri_normal(t: Tri) -> vec3f {
    return cross(t.p1 - t.p0, t.p2 - t.p0);
}

fn pixel_ray(i: u32, j: u32) -> vec3f {
    let uv = (vec2f(f32(i), f32(j)) + 0.5 - u.principal) / u.focal;
    return vec3f(uv, 1.0);
}

// a_k = det[r, p_{k+1}, p_{k+2}] written with edge vectors.
fn edge_functions(t: Tri, r: vec3f) -> vec3f {
    return vec3f(
        dot(r, cross(t.p1, t.p2 - t.p1)),
        dot(r, cross(t.p2, t.p0 - t.p2)),
        dot(r, cross(t.p0, t.p1 - t.p0)),
    );
}

// The ray line passes through the triangle (both windings; zero-sum rays miss).
fn inside(a: vec3f) -> bool {
    let s = a.x + a.y + a.z;
    return (s > 0.0 && all(a >= vec3f(0.0))) || (s < 0.0 && all(a <= vec3f(0.0)));
}

// View depth of the hit, or -1 when the pixel misses or the hit is outside (near, far).
fn hit_depth(t: Tri, n: vec3f, r: vec3f) -> f32 {
    if !inside(edge_functions(t, r)) {
        return -1.0;
    }
    let den = dot(n, r);
    if den == 0.0 {
        return -1.0;
    }
    let z = dot(n, t.p0) / den;
    if z > u.near && z < u.far {
        return z;
    }
    return -1.0;
}

fn add_point(lohi: ptr<function, vec4f>, p: vec3f) {
    let uv = u.focal * p.xy / p.z + u.principal;
    *lohi = vec4f(min((*lohi).xy, uv), max((*lohi).zw, uv));
}

// Corner a if beyond the near plane, and the edge's crossing of it (Sutherland–Hodgman).
fn clip_edge(lohi: ptr<function, vec4f>, a: vec3f, b: vec3f) {
    if a.z >= u.near {
        add_point(lohi, a);
    }
    if (a.z >= u.near) != (b.z >= u.near) {
        let s = (u.near - a.z) / (b.z - a.z);
        add_point(lohi, vec3f((a + (b - a) * s).xy, u.near));
    }
}

// Inclusive pixel box (i0, j0, i1, j1) of the pixel centres within BOX_SLACK of the projected
// part of t beyond the near plane; i1 < i0 when empty or off-image. Twin of
// `reference::pixel_box`. The slack covers the f32 rounding of the projection and of the hit
// test (both ~1e-4 px at 400 px); a tighter box matters: most mesh-in-the-loop triangles cover
// at most a pixel centre or two, and a box padded to whole pixels tested ~9 pixels each.
const BOX_SLACK: f32 = 0.05;
fn pixel_box(t: Tri) -> vec4i {
    var lohi = vec4f(3.0e38, 3.0e38, -3.0e38, -3.0e38);
    // Edges written out rather than a loop over a private array of corners, which lavapipe may
    // keep in memory.
    clip_edge(&lohi, t.p0, t.p1);
    clip_edge(&lohi, t.p1, t.p2);
    clip_edge(&lohi, t.p2, t.p0);
    if lohi.x > lohi.z {
        return vec4i(0, 0, -1, -1);
    }
    // Centres i + 0.5 within BOX_SLACK px of [lo, hi]; clamped in float before converting
    // (projections near the plane can be huge).
    let size = vec2f(u.image_size);
    let first = clamp(ceil(lohi.xy - 0.5 - BOX_SLACK), vec2f(0.0), size);
    let last = clamp(floor(lohi.zw - 0.5 + BOX_SLACK), vec2f(-1.0), size - 1.0);
    return vec4i(vec2i(first), vec2i(last));
}
