// Subgroup per-thread scan for prefix_sum.wgsl; needs wgpu::Features::SUBGROUP. (naga 30 rejects
// the WGSL `enable subgroups;` directive and gates subgroup ops on the device feature instead.)
// Assumes, as all drivers we know do for 1-D workgroups, that subgroup k holds the invocations
// k*size .. k*size+size-1 in local-index order (lane order = local index order).

struct Ids {
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(subgroup_invocation_id) lane: u32,
    @builtin(subgroup_size) sg_size: u32,
}

// One total per subgroup: at most WG / 4 (wgpu's smallest subgroup size) = 32 slots; 64 leaves
// room for WG = 256.
var<workgroup> subgroup_totals: array<u32, 64>;

fn exclusive_scan_threads(ids: Ids, value: u32) -> u32 {
    let within = subgroupExclusiveAdd(value);
    let subgroup = ids.lid / ids.sg_size;
    if ids.lane == ids.sg_size - 1u {
        subgroup_totals[subgroup] = within + value;
    }
    workgroupBarrier();
    // At most 31 earlier subgroups (15 on lavapipe, 3 on NVIDIA); every lane of a subgroup reads
    // the same word, a broadcast, so a loop beats another barrier-bound tree.
    var offset = 0u;
    for (var j = 0u; j < subgroup; j++) {
        offset += subgroup_totals[j];
    }
    return offset + within;
}
