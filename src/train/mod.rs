//! Joint pose–appearance training (GloSplat, SPEC §4): the CPU building blocks.
//!
//! - [`joint_ba`]: the Huber reprojection loss on separate track points, analytic gradients.
//! - [`pose_update`]: SE(3) exponential, per-pose Adam applied by left composition.
//! - [`mcmc`]: 3DGS-MCMC densification (relocation, growth, position noise, regularizers).
//! - [`split`]: the held-out evaluation views (SPEC §7).
//! - [`checkpoint`]: versioned, atomically written training state.

pub mod checkpoint;
pub mod joint_ba;
pub mod mcmc;
pub mod pose_update;
pub mod split;
