//! The error type of the splatting GPU kernels.

use crate::gpu::{GpuError, PrefixSumError};

/// Why a splatting kernel could not be built or run.
#[derive(Debug, thiserror::Error)]
pub enum SplatGpuError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    PrefixSum(#[from] PrefixSumError),
    #[error(
        "native f32 atomics requested, but the adapter {adapter:?} lacks SHADER_FLOAT32_ATOMIC"
    )]
    F32AtomicsUnavailable { adapter: String },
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
