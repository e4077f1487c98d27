//! Evaluation: pose metrics against a reference, mesh accuracy against a GT mesh (SPEC §7).

pub mod mesh_accuracy;
pub mod mesh_nvs;
pub mod pose;

pub use mesh_accuracy::{
    mesh_accuracy, mesh_accuracy_files, MeshAccuracyOptions, MeshAccuracyReport,
};
pub use pose::{compare_poses, PoseComparison, PoseComparisonError, PoseMetricsOptions, Stats};
