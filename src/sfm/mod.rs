//! Global structure from motion (SPEC §2): view graph, relative poses, rotation averaging, global
//! positioning, tracks, bundle adjustment; [`mapper::run_global_sfm`] runs them all.

pub mod compare_colmap;
pub mod filtering;
pub mod focal_calibration;
pub mod incremental;
pub mod mapper;
pub mod output;
pub(crate) mod output_commit;
pub mod registration;
pub mod relative_pose;
pub mod rotation_averaging;
pub mod sanity;
pub mod tracks;
pub mod triangulate_known;
pub mod view_graph;

pub use mapper::{run_global_sfm, Progress, SfmError, SfmOptions, SfmResult, SfmStats};
