// Portable per-thread scan for prefix_sum.wgsl: workgroup memory and barriers only.

struct Ids {
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
}

var<workgroup> thread_sums: array<u32, WG>;

// Hillis–Steele: log2(WG) = 7 steps of 2 barriers. Its extra additions cost less than Blelloch's
// second sweep and its extra barriers.
fn exclusive_scan_threads(ids: Ids, value: u32) -> u32 {
    thread_sums[ids.lid] = value;
    workgroupBarrier();
    for (var step = 1u; step < WG; step <<= 1u) {
        var sum = thread_sums[ids.lid];
        if ids.lid >= step {
            sum += thread_sums[ids.lid - step];
        }
        workgroupBarrier();
        thread_sums[ids.lid] = sum;
        workgroupBarrier();
    }
    return thread_sums[ids.lid] - value;
}
