//! Joint pose–appearance training (GloSplat, SPEC §4).
//!
//! Kernels and references:
//! - [`loss`]: `(1 − λ)·L1 + λ·(1 − SSIM)` and its gradient (CPU reference), SSIM, PSNR.
//! - [`loss_gpu`]: the same loss on the GPU ([`PhotometricLoss`]): separable window passes,
//!   gradient written per pixel, deterministic tree reduction of the value.
//! - [`adam`]: Adam (torch / 3DGS formulation) on the CPU and the GPU ([`AdamGpu`]), with
//!   non-finite gradient reporting; the 3DGS learning rates and the means' exponential decay.
//! - [`mcmc_gpu`]: the per-step MCMC regularizers and mean noise on the GPU scene buffers.
//!
//! CPU building blocks:
//! - [`joint_ba`]: the Huber reprojection loss on separate track points, analytic gradients.
//! - [`pose_update`]: SE(3) exponential, per-pose Adam applied by left composition.
//! - [`pre_bundle`]: Ceres bundle adjustment of poses and track points before a joint run.
//! - [`mcmc`]: 3DGS-MCMC relocation and growth.
//! - [`split`]: the held-out evaluation views (SPEC §7).
//! - [`checkpoint`]: versioned, atomically written training state.
//! - [`views`]: training views (undistorted, downscaled targets) from a COLMAP model.

pub mod adam;
pub mod checkpoint;
pub mod config;
pub mod joint_ba;
pub mod loss;
pub mod loss_gpu;
pub mod mcmc;
pub mod mcmc_gpu;
pub mod mesh_loop;
pub mod params;
pub mod pose_update;
pub mod pre_bundle;
pub mod report;
pub mod run;
pub mod split;
pub mod trainer;
pub mod views;

pub use adam::{
    adam_on_gpu, adam_step, AdamGpu, AdamGpuRun, AdamOptions, AdamState, AdamStep,
    ExponentialSchedule, LearningRates, LrSplit, NonFinite,
};
pub use loss::{
    photometric_loss, photometric_loss_with_options, psnr, ssim, ssim_map, LossOptions,
};
pub use loss_gpu::{photometric_loss_on_gpu, PhotometricLoss};

use crate::gpu::GpuError;

/// Errors of the training kernels and their references.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("image of {width}×{height} pixels is empty or too large")]
    EmptyImage { width: usize, height: usize },
    #[error("{which} image holds {len} pixels, but {width}×{height} needs {}", width * height)]
    ImageSize {
        which: &'static str,
        len: usize,
        width: usize,
        height: usize,
    },
    #[error("bad loss options: {0}")]
    BadLossOptions(String),
    #[error("bad Adam options: {0}")]
    BadAdamOptions(String),
    #[error("{which} holds {len} values, but the parameters hold {expected}")]
    LengthMismatch {
        which: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("Adam step numbers start at 1 (bias correction 1 − β^t), got 0")]
    StepZero,
    #[error("{which} buffer holds {size} bytes, fewer than the {needed} bytes needed")]
    BufferTooSmall {
        which: &'static str,
        size: u64,
        needed: u64,
    },
    #[error("the {written} buffer is also bound as {read}; pass distinct buffers")]
    AliasedBuffers {
        written: &'static str,
        read: &'static str,
    },
    #[error("{which} buffer lacks STORAGE usage")]
    NotStorage { which: &'static str },
    #[error("{what} needs {needed}, more than the device's limit of {limit}; use a smaller image")]
    TooLarge {
        what: &'static str,
        needed: u64,
        limit: u64,
    },
    #[error(
        "the photometric loss needs {needed} storage buffers per shader stage; the device allows \
         {limit}"
    )]
    TooFewStorageBindings { needed: u32, limit: u32 },
}

/// Checks a caller's buffer: STORAGE usage and at least `needed` bytes.
pub(crate) fn check_buffer(
    which: &'static str,
    buffer: &wgpu::Buffer,
    needed: u64,
) -> Result<(), TrainError> {
    if !buffer.usage().contains(wgpu::BufferUsages::STORAGE) {
        return Err(TrainError::NotStorage { which });
    }
    if buffer.size() < needed {
        return Err(TrainError::BufferTooSmall {
            which,
            size: buffer.size(),
            needed,
        });
    }
    Ok(())
}

/// The shared workgroup grid (`crate::gpu::workgroup_grid`).
pub(crate) use crate::gpu::workgroup_grid as grid_1d;
