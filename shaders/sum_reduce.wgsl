// Deterministic sum of an f32 array: each workgroup adds 512 consecutive values by a fixed
// tree (no atomics) and writes `scale · sum` to out[workgroup]. Repeated level by level until one
// value is left; the order of additions depends only on the length.

const WG: u32 = 256u;

struct Params {
    len: u32,
    scale: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read_write> sums: array<f32>;

var<workgroup> partial: array<f32, WG>;

@compute @workgroup_size(256)
fn sum_blocks(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(num_workgroups) groups: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let block = wid.y * groups.x + wid.x;
    // Uniform per workgroup: the folded grid may hold a few workgroups past the end.
    if block * 2u * WG >= params.len {
        return;
    }
    let first = block * 2u * WG + lid;
    var sum = 0.0;
    if first < params.len {
        sum = values[first];
    }
    if first + WG < params.len {
        sum += values[first + WG];
    }
    partial[lid] = sum;
    workgroupBarrier();
    for (var stride = WG / 2u; stride > 0u; stride /= 2u) {
        if lid < stride {
            partial[lid] += partial[lid + stride];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        sums[block] = params.scale * partial[0];
    }
}
