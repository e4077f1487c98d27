//! Rigid and similarity transforms, their estimation, two-view geometry, absolute pose (P3P),
//! triangulation, and robust estimation in general.
//!
//! Poses are `nalgebra::Isometry3<f64>` named by frame (`cam_from_world`, `world_from_cam`);
//! similarity transforms are [`Sim3`].

pub mod absolute_pose;
pub mod essential;
pub mod fundamental;
pub mod homography;
pub mod lo_msac;
pub mod polynomial;
pub mod pose;
pub mod quaternion;
pub mod ransac;
pub mod sim3;
pub mod triangulation;

pub use absolute_pose::{
    estimate_absolute_pose, AbsolutePose, AbsolutePoseEstimator, AbsolutePoseOptions,
    PoseCorrespondence,
};
pub use essential::{Correspondence, EssentialEstimator};
pub use pose::{
    camera_radius, centre, pose_from_qvec_tvec, pose_from_rotation_centre, qvec, rms_spread,
};
pub use ransac::{ransac, Estimator, RansacOptions, RansacReport};
pub use sim3::{robust_umeyama, umeyama, Sim3, Sim3Error};
