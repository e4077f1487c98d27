//! WGSL snippets of the rasterize backward (shaders/splat_rasterize_backward.wgsl): the float
//! atomics (`grad_add`, [`super::AtomicsMode`]) and the per-tile sums (`acc_*`,
//! [`super::BackwardSums`]) that [`super::RasterKernels`] splices in before the kernel.

pub(super) const NATIVE_ADD_WGSL: &str = "
@group(0) @binding(8) var<storage, read_write> grads: array<atomic<f32>>;
fn grad_add(i: u32, v: f32) {
    atomicAdd(&grads[i], v);
}
";

pub(super) const CAS_ADD_WGSL: &str = "
@group(0) @binding(8) var<storage, read_write> grads: array<atomic<u32>>;
fn grad_add(i: u32, v: f32) {
    var old = atomicLoad(&grads[i]);
    loop {
        let r = atomicCompareExchangeWeak(&grads[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}
";

/// `acc_add` of the variants that add to the global accumulator at once: field `i % 13` of
/// batch Gaussian `i / 13`.
pub(super) const GLOBAL_ADD_WGSL: &str = "
fn acc_add(i: u32, v: f32) {
    grad_add(batch_id[i / ACC_FIELDS] * G_STRIDE + i % ACC_FIELDS, v);
}
";

/// Each pixel term straight to the global accumulator (nothing left to flush).
pub(super) const DIRECT_SUMS_WGSL: &str = "
fn acc_init() {}
fn acc_active_end(last: u32) -> u32 {
    return last;
}
fn acc_any(b: bool) -> bool {
    return b;
}
fn acc_terms(j: u32, live: bool, t: Terms) {
    if live {
        add_nonzero_terms(j, t);
    }
}
fn acc_flush(li: u32, count: u32) {}
";

/// Lane index and size of the invocation's subgroup (`acc_init`; every invocation is active
/// there, so the lane index is the exclusive count of the lanes before it) and the subgroup sum
/// of one Gaussian's terms.
pub(super) const SUBGROUP_COMMON_WGSL: &str = "
var<private> acc_lane: u32;
var<private> acc_size: u32;
fn subgroup_init() {
    acc_size = subgroupAdd(1u);
    acc_lane = subgroupExclusiveAdd(1u);
}
fn subgroup_terms(live: bool, t: Terms) -> Terms {
    if !subgroupAny(live) {
        return Terms(vec4f(0.0), vec4f(0.0), vec4f(0.0), 0.0);
    }
    return Terms(subgroupAdd(t.a), subgroupAdd(t.b), subgroupAdd(t.c), subgroupAdd(t.d));
}
";

/// Terms summed over the subgroup's lanes, then one global add per nonzero field, the fields
/// spread over the lanes (lane l adds fields l, l + size, …).
pub(super) const SUBGROUP_SUMS_WGSL: &str = "
fn acc_init() {
    subgroup_init();
}
fn acc_active_end(last: u32) -> u32 {
    return subgroupMax(last);
}
fn acc_any(b: bool) -> bool {
    return subgroupAny(b);
}
fn acc_terms(j: u32, live: bool, t: Terms) {
    let sums = subgroup_terms(live, t);
    for (var field = acc_lane; field < ACC_FIELDS; field += acc_size) {
        let v = term(sums, field);
        if v != 0.0 {
            acc_add(j * ACC_FIELDS + field, v);
        }
    }
}
fn acc_flush(li: u32, count: u32) {}
";

/// Workgroup sums per batch Gaussian: naga has no f32 atomics in workgroup memory, so they are
/// compare-exchange loops on `atomic<u32>`; the flush at the end of the batch adds (and zeroes)
/// each nonzero sum.
pub(super) const WORKGROUP_SUMS_WGSL: &str = "
var<workgroup> acc: array<atomic<u32>, ACC_LEN>;
fn acc_init() {}
fn acc_active_end(last: u32) -> u32 {
    return last;
}
fn acc_any(b: bool) -> bool {
    return b;
}
fn acc_add(i: u32, v: f32) {
    var old = atomicLoad(&acc[i]);
    loop {
        let r = atomicCompareExchangeWeak(&acc[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}
fn acc_terms(j: u32, live: bool, t: Terms) {
    if live {
        add_nonzero_terms(j, t);
    }
}
fn acc_flush(li: u32, count: u32) {
    workgroupBarrier();
    for (var e = li; e < count * ACC_FIELDS; e += THREADS) {
        let v = bitcast<f32>(atomicExchange(&acc[e], 0u));
        if v != 0.0 {
            grad_add(batch_id[e / ACC_FIELDS] * G_STRIDE + e % ACC_FIELDS, v);
        }
    }
}
";
