//! Evaluation: pose metrics against a reference (SPEC §7).

pub mod pose;

pub use pose::{compare_poses, PoseComparison, PoseMetricsOptions, Stats};
