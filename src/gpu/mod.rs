//! The wgpu context and compute kernels.
//!
//! - [`context`]: adapter choice (env `GLOMESH_ADAPTER`, `WGPU_BACKEND`), feature probing,
//!   buffer/pipeline helpers and the CPU↔GPU sync counter.
//! - [`add_assign`]: `dst += src`, gradients from the CPU joining a gradient buffer.
//! - [`prefix_sum`]: exclusive scan of `u32` (tile offsets, compaction).
//! - [`runtime_dir`]: a private `XDG_RUNTIME_DIR` where none is set, so Mesa stays quiet.
//!
//! # Parameters are read-only storage buffers, not uniforms
//! Every kernel's small parameter block (render uniforms with the camera pose, Adam's step and
//! rate, sort and scan lengths, …) is bound as `var<storage, read>`. Mesa's lavapipe (22.3,
//! the CI adapter) inlines uniform-buffer values that feed control flow into the shader and
//! compiles a new variant for every new set of values, so a uniform that changes every step —
//! the pose of the view being trained, the intersection count — recompiled kernels every step.
//! Measured (`cargo bench --bench splat_render -- --gpu-only --rotate-per-frame 1e-5` on
//! garden-mini; the uniform numbers from an equivalent temporary patch before the option):
//! forward + backward 0.83 s → 3.79 s per frame with uniforms, 0.87 s either way with storage; `glomesh train` on lund-mini (100 steps at
//! 1/8 size) ran 0.51 steps/s with pose updates against 6.92 with frozen poses, 78% of the
//! time in LLVM. A uniform read is no faster than a storage read on lavapipe; on hardware the
//! parameters are read once per invocation.

pub mod add_assign;
pub mod context;
pub mod prefix_sum;
pub mod runtime_dir;

pub use context::{
    buffer_entry, workgroup_grid, AdapterReport, GpuContext, GpuError, GpuFeatures, GpuLimits,
    GpuOptions,
};
pub use prefix_sum::{PrefixSum, PrefixSumError, PrefixSumScratch, ScanVariant};
