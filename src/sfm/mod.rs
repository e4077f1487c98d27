//! Global structure from motion (SPEC §2): view graph, relative poses, rotation averaging, global
//! positioning, tracks, bundle adjustment.

pub mod relative_pose;
pub mod rotation_averaging;
pub mod tracks;
