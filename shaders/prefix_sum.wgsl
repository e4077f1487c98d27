// Exclusive prefix sum of u32, one 2048-element block per workgroup.
//
// This file holds the bindings and entry points. It is compiled after one of two variant files
// that define `struct Ids` (the entry points' builtins) and
// `fn exclusive_scan_threads(ids: Ids, value: u32) -> u32` (the scan of one value per thread):
// prefix_sum_workgroup.wgsl (barriers only, portable) or prefix_sum_subgroup.wgsl (subgroup ops).
//
// Additions wrap modulo 2^32 (WGSL u32 arithmetic), so results equal a wrapping CPU scan.
//
// Multi-level use (driven from src/gpu/prefix_sum.rs):
//   scan_blocks / scan_blocks_in_place: each block scanned locally, its total to block_sums;
//   the block sums are scanned the same way (recursively) until one block remains;
//   add_block_offsets: each block adds its scanned block sum back.

// 128 threads × 16 consecutive elements each: the per-thread sequential part needs no barriers,
// and the barrier-bound tree then spans 128 values, not 2048. Measured on lavapipe (1 M / 16 M
// elements, portable): 256×4 took 88 ms / 1.79 s, 256×8 56 ms / 1.02 s, 128×16 47 ms / 0.82 s.
// The 8 KiB tile fits WebGPU's 16 KiB default workgroup-storage limit.
const WG: u32 = 128u;
const ITEMS: u32 = 16u;
const BLOCK: u32 = 2048u; // WG * ITEMS

struct Params {
    // Elements in this level's data.
    len: u32,
    // Blocks in this level (ceil(len / BLOCK)); the grid may have more workgroups (2-D dispatch).
    num_blocks: u32,
}

@group(0) @binding(0) var<storage, read> src: array<u32>;
@group(0) @binding(1) var<storage, read_write> dst: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(3) var<storage, read> params: Params;
@group(0) @binding(4) var<storage, read> block_offsets: array<u32>;

// One word of padding per 32 keeps the per-thread runs (stride ITEMS) off a single shared-memory
// bank on hardware GPUs (32 banks of 4 bytes): 2-way instead of 16-way conflicts.
var<workgroup> tile: array<u32, BLOCK + BLOCK / 32u>;

fn padded(slot: u32) -> u32 {
    return slot + slot / 32u;
}

// Grids wider than the 65535-workgroup dimension limit are folded into y.
fn block_index(ids: Ids) -> u32 {
    return ids.wid.x + ids.wid.y * ids.nwg.x;
}

// Scans `tile` in place (exclusive) and stores the block total. Called by all threads.
fn scan_tile(ids: Ids, block: u32) {
    workgroupBarrier();
    let base = ids.lid * ITEMS;
    var local: array<u32, ITEMS>;
    var run = 0u;
    for (var i = 0u; i < ITEMS; i++) {
        local[i] = run;
        run += tile[padded(base + i)];
    }
    let offset = exclusive_scan_threads(ids, run);
    for (var i = 0u; i < ITEMS; i++) {
        tile[padded(base + i)] = offset + local[i];
    }
    if ids.lid == WG - 1u && block < params.num_blocks {
        block_sums[block] = offset + run;
    }
    workgroupBarrier();
}

// Loads and stores are strided by WG so that neighbouring threads touch neighbouring words.
@compute @workgroup_size(WG)
fn scan_blocks(ids: Ids) {
    let block = block_index(ids);
    let start = block * BLOCK;
    for (var i = 0u; i < ITEMS; i++) {
        let slot = i * WG + ids.lid;
        var value = 0u;
        if start + slot < params.len {
            value = src[start + slot];
        }
        tile[padded(slot)] = value;
    }
    scan_tile(ids, block);
    for (var i = 0u; i < ITEMS; i++) {
        let slot = i * WG + ids.lid;
        if start + slot < params.len {
            dst[start + slot] = tile[padded(slot)];
        }
    }
}

// Same as scan_blocks with source = destination (wgpu forbids binding one buffer as both a
// read-only and a read-write storage binding in one dispatch).
@compute @workgroup_size(WG)
fn scan_blocks_in_place(ids: Ids) {
    let block = block_index(ids);
    let start = block * BLOCK;
    for (var i = 0u; i < ITEMS; i++) {
        let slot = i * WG + ids.lid;
        var value = 0u;
        if start + slot < params.len {
            value = dst[start + slot];
        }
        tile[padded(slot)] = value;
    }
    scan_tile(ids, block);
    for (var i = 0u; i < ITEMS; i++) {
        let slot = i * WG + ids.lid;
        if start + slot < params.len {
            dst[start + slot] = tile[padded(slot)];
        }
    }
}

@compute @workgroup_size(WG)
fn add_block_offsets(ids: Ids) {
    let block = block_index(ids);
    // Block 0's offset is 0 by construction of an exclusive scan.
    if block == 0u || block >= params.num_blocks {
        return;
    }
    let offset = block_offsets[block];
    let start = block * BLOCK;
    for (var i = 0u; i < ITEMS; i++) {
        let index = start + i * WG + ids.lid;
        if index < params.len {
            dst[index] += offset;
        }
    }
}
