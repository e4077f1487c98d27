// Projection forward: one thread per Gaussian, scene + uniforms → one `Projected` record
// (layout::ProjectedGpu), all zeros when culled. Compiled after splat_project_common.wgsl, which
// holds the model (`project_gaussian`) and the scene/uniform bindings 0..=5, 15, 16.

@group(0) @binding(6) var<storage, read_write> projected: array<Projected>;

@compute @workgroup_size(WG)
fn project(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) nwg: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = gaussian_index(wid, nwg, lid);
    if i >= u.num_gaussians {
        return;
    }
    let v = project_gaussian(i);
    // Zero-initialized: a culled Gaussian is all zeros (the tile pass tests opacity == 0).
    var out: Projected;
    if v.ok {
        out.mean2d = v.mean2d;
        out.depth = v.mean_cam.z;
        out.opacity = v.opacity;
        out.conic = v.conic;
        out.color = v.color;
        out.normal = v.normal_cam;
        out.extent = v.extent;
        out.m2_max = v.m2_max;
    }
    projected[i] = out;
}
