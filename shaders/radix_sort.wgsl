// One pass of a stable LSD radix sort of u32 keys with u32 payloads: 4-bit digits, portable
// (workgroup memory and barriers only, no subgroups).
//
// Per pass (driven from src/splat/gpu/sort.rs):
//   histogram: each workgroup counts the digits of its BLOCK keys into
//              hist[digit * num_blocks + block] (digit-major, so that one exclusive scan of hist
//              gives every (digit, block) its first output slot);
//   (exclusive scan of hist with crate::gpu::PrefixSum)
//   scatter:   each workgroup ranks its keys per digit in input order and writes them to
//              hist[digit, block] + rank.
//
// Stability: thread t of a block owns the ITEMS consecutive keys t·ITEMS .. t·ITEMS + ITEMS, so
// "thread, then item" is input order. A key's rank is (keys of its digit in earlier threads,
// from a scan of the per-thread digit counts) + (keys of its digit earlier in its own run).

const WG: u32 = 128u;
const ITEMS: u32 = 16u;
const BLOCK: u32 = 2048u; // WG * ITEMS
const RADIX: u32 = 16u;

struct Params {
    len: u32,
    num_blocks: u32,
    shift: u32,
    _pad: u32,
}

@group(0) @binding(0) var<storage, read> keys_in: array<u32>;
@group(0) @binding(1) var<storage, read> values_in: array<u32>;
@group(0) @binding(2) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(3) var<storage, read_write> values_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> hist: array<u32>;
@group(0) @binding(5) var<storage, read> params: Params;

var<workgroup> bins: array<atomic<u32>, RADIX>;
// counts[digit * WG + thread], then its exclusive scan in that (digit-major) order.
var<workgroup> counts: array<u32, 2048>; // RADIX * WG
var<workgroup> thread_sums: array<u32, WG>;

fn digit_of(key: u32) -> u32 {
    return (key >> params.shift) & (RADIX - 1u);
}

@compute @workgroup_size(128)
fn histogram(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3u) {
    let block = wid.x;
    if lid < RADIX {
        atomicStore(&bins[lid], 0u);
    }
    workgroupBarrier();
    for (var i = 0u; i < ITEMS; i++) {
        let idx = block * BLOCK + i * WG + lid;
        if idx < params.len {
            atomicAdd(&bins[digit_of(keys_in[idx])], 1u);
        }
    }
    workgroupBarrier();
    if lid < RADIX {
        hist[lid * params.num_blocks + block] = atomicLoad(&bins[lid]);
    }
}

@compute @workgroup_size(128)
fn scatter(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3u) {
    let block = wid.x;
    let base = block * BLOCK + lid * ITEMS;
    var own: array<u32, RADIX>;
    for (var d = 0u; d < RADIX; d++) {
        own[d] = 0u;
    }
    for (var i = 0u; i < ITEMS; i++) {
        let idx = base + i;
        if idx < params.len {
            own[digit_of(keys_in[idx])] += 1u;
        }
    }
    for (var d = 0u; d < RADIX; d++) {
        counts[d * WG + lid] = own[d];
    }
    workgroupBarrier();

    // Exclusive scan of counts: thread t scans its RADIX consecutive entries serially, then the
    // WG run totals are scanned (Hillis–Steele), then each run adds its offset.
    var run = 0u;
    for (var e = 0u; e < RADIX; e++) {
        let v = counts[lid * RADIX + e];
        counts[lid * RADIX + e] = run;
        run += v;
    }
    thread_sums[lid] = run;
    workgroupBarrier();
    for (var step = 1u; step < WG; step = step << 1u) {
        var add = 0u;
        if lid >= step {
            add = thread_sums[lid - step];
        }
        workgroupBarrier();
        thread_sums[lid] += add;
        workgroupBarrier();
    }
    let offset = thread_sums[lid] - run; // inclusive → exclusive
    for (var e = 0u; e < RADIX; e++) {
        counts[lid * RADIX + e] += offset;
    }
    workgroupBarrier();

    // counts[d·WG + t] − counts[d·WG] = keys of digit d in threads before t.
    var seen: array<u32, RADIX>;
    for (var d = 0u; d < RADIX; d++) {
        seen[d] = 0u;
    }
    for (var i = 0u; i < ITEMS; i++) {
        let idx = base + i;
        if idx < params.len {
            let key = keys_in[idx];
            let d = digit_of(key);
            let slot = hist[d * params.num_blocks + block] + counts[d * WG + lid]
                - counts[d * WG] + seen[d];
            seen[d] += 1u;
            keys_out[slot] = key;
            values_out[slot] = values_in[idx];
        }
    }
}
