//! [`TrainingError`]: the failures of a training run.

use std::path::PathBuf;

use super::super::{checkpoint, joint_ba, mcmc};

/// Failures of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    #[error("no training view: the model has {0} registered images")]
    NoViews(usize),
    #[error("the model has no 3D points to start the Gaussians from")]
    NoPoints,
    #[error(
        "non-finite gradient at step {step} in {group} (element {index}, Gaussian {gaussian}); \
         training stopped, the last good checkpoint is kept"
    )]
    NonFinite {
        step: u32,
        group: &'static str,
        index: u32,
        gaussian: u32,
    },
    #[error(
        "non-finite parameter at step {step} in {group} (element {index}, Gaussian {gaussian}); \
         training stopped, the last good checkpoint is kept"
    )]
    NonFiniteParameter {
        step: u32,
        group: &'static str,
        index: u32,
        gaussian: u32,
    },
    #[error(
        "--merge-tracks: the model has {points} track points but the scene only {gaussians} \
         Gaussians"
    )]
    MergeTracks { points: usize, gaussians: usize },
    #[error("the parameter table has no {0} group")]
    MissingGroup(&'static str),
    #[error(transparent)]
    GroupLength(#[from] super::super::params::LengthError),
    #[error("a parameter group named {0} is already in the table")]
    DuplicateGroup(&'static str),
    #[error("parameter groups and terms are added before the first step (at step {0})")]
    AfterStart(u32),
    #[error("no loss kernel for a view of {0}×{1} pixels")]
    NoKernelForSize(usize, usize),
    #[error("non-finite pose gradient at step {step} (view {view}); training stopped")]
    NonFinitePose { step: u32, view: String },
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    Splat(#[from] crate::splat::gpu::error::SplatGpuError),
    #[error(transparent)]
    Kernel(#[from] super::super::TrainError),
    #[error(transparent)]
    JointBa(#[from] joint_ba::JointBaError),
    #[error(transparent)]
    PoseUpdate(#[from] super::super::pose_update::PoseUpdateError),
    #[error(transparent)]
    Mcmc(#[from] mcmc::McmcError),
    #[error(transparent)]
    Split(#[from] super::super::split::SplitError),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error("mesh phase at step {step}: {message}")]
    MeshPhase { step: u32, message: String },
    #[error("checkpoint {}: {kind}", path.display())]
    Resume {
        path: PathBuf,
        kind: checkpoint::CheckpointErrorKind,
    },
}
