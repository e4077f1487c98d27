//! The error type of the GPU splatting kernels.

use crate::gpu::{GpuError, PrefixSumError};
use crate::splat::reference::RenderError;

/// Why a GPU splatting call failed.
#[derive(Debug, thiserror::Error)]
pub enum SplatGpuError {
    /// Device, shader or readback failure.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    PrefixSum(#[from] PrefixSumError),
    /// Bad scene, pose or intrinsics (the reference renderer's checks and messages).
    #[error(transparent)]
    Input(#[from] RenderError),
    #[error("projected gradients hold {got} f32, {expected} expected ({per} per Gaussian)")]
    ProjectedGradsLength {
        got: usize,
        expected: usize,
        per: usize,
    },
    #[error(
        "{which} buffer holds {size} bytes, fewer than the {needed} bytes {count} Gaussians need"
    )]
    BufferTooSmall {
        which: &'static str,
        size: u64,
        needed: u64,
        count: usize,
    },
    #[error("{which} has {got} Gaussians, the scene has {expected}")]
    CountMismatch {
        which: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("{count} Gaussians exceed what one dispatch can index ({limit})")]
    TooManyGaussians { count: usize, limit: u64 },
    #[error(
        "the device allows {available} storage buffers per shader stage; {kernel} needs {needed}"
    )]
    StorageBufferLimit {
        kernel: &'static str,
        needed: u32,
        available: u32,
    },
    #[error(
        "native f32 atomics requested, but the adapter {adapter:?} lacks SHADER_FLOAT32_ATOMIC"
    )]
    F32AtomicsUnavailable { adapter: String },
    #[error("{sums} backward sums need subgroups, which the adapter {adapter:?} lacks")]
    BackwardSumsUnavailable { sums: String, adapter: String },
    #[error("{what}: {got} exceeds the limit of {limit}")]
    TooLarge {
        what: &'static str,
        got: u64,
        limit: u64,
    },
    #[error("{what} has {got} entries, expected {expected}")]
    Shape {
        what: &'static str,
        got: usize,
        expected: usize,
    },
}
