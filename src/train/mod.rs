//! Joint pose–appearance training (GloSplat, SPEC §4).
//!
//! - [`mcmc_gpu`]: the per-step MCMC regularizers and mean noise on the GPU scene buffers.

pub mod mcmc_gpu;
pub mod views;
