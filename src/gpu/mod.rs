//! The wgpu context and compute kernels.
//!
//! - [`context`]: adapter choice (env `GLOMESH_ADAPTER`, `WGPU_BACKEND`), feature probing,
//!   buffer/pipeline helpers and the CPU↔GPU sync counter.
//! - [`prefix_sum`]: exclusive scan of `u32` (tile offsets, compaction).

pub mod context;
pub mod prefix_sum;

pub use context::{
    buffer_entry, workgroup_grid, AdapterReport, GpuContext, GpuError, GpuFeatures, GpuLimits,
    GpuOptions,
};
pub use prefix_sum::{PrefixSum, PrefixSumError, PrefixSumScratch, ScanVariant};
