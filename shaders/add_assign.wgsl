// dst[i] += src[i] for i < n: adds gradients computed elsewhere (the mesh phase's, uploaded from
// the CPU) into a parameter's gradient buffer. CPU twin: src/gpu/add_assign.rs.

@group(0) @binding(0) var<storage, read> n: u32;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(2) var<storage, read> src: array<f32>;

@compute @workgroup_size(256)
fn add_assign(@builtin(global_invocation_id) gid: vec3u,
              @builtin(num_workgroups) nwg: vec3u) {
    let i = gid.x + gid.y * nwg.x * 256u;
    if (i >= n) {
        return;
    }
    dst[i] += src[i];
}
