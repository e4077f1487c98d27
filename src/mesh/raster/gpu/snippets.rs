//! WGSL snippets that src/mesh/raster/gpu/mod.rs splices between the common part and a kernel:
//! the visibility update of the rasterize pass ([`super::Visibility`]) and the gradient atomics
//! of the backward ([`super::AtomicsMode`]).

pub(super) const VISIBILITY_U64_WGSL: &str = "
@group(0) @binding(4) var<storage, read_write> visibility: array<atomic<u64>>;
fn visibility_update(p: u32, z: f32, face: u32) {
    let key = (u64(bitcast<u32>(z)) << 32u) | u64(face);
    atomicMax(&visibility[p], ~key);
}
";

/// Record `2p + 1` holds ¬depth bits, `2p` ¬face: the halves of the u64 key, so the resolve pass
/// reads both paths alike.
pub(super) const VISIBILITY_U32_WGSL: &str = "
@group(0) @binding(4) var<storage, read_write> visibility: array<atomic<u32>>;
@group(0) @binding(10) var<storage, read> phase: u32;
fn visibility_update(p: u32, z: f32, face: u32) {
    let key = ~bitcast<u32>(z);
    if phase == 0u {
        atomicMax(&visibility[2u * p + 1u], key);
    } else if atomicLoad(&visibility[2u * p + 1u]) == key {
        atomicMax(&visibility[2u * p], ~face);
    }
}
";

pub(super) const NATIVE_ADD_WGSL: &str = "
@group(0) @binding(11) var<storage, read_write> grad_positions: array<atomic<f32>>;
fn grad_add(i: u32, v: f32) {
    atomicAdd(&grad_positions[i], v);
}
";

pub(super) const CAS_ADD_WGSL: &str = "
@group(0) @binding(11) var<storage, read_write> grad_positions: array<atomic<u32>>;
fn grad_add(i: u32, v: f32) {
    var old = atomicLoad(&grad_positions[i]);
    loop {
        let r = atomicCompareExchangeWeak(&grad_positions[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}
";
