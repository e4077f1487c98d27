//! Path F: features and matches made here instead of by COLMAP's SIFT. XFeat keypoints and
//! descriptors, pairs chosen by retrieval, matches, geometric verification, written as a COLMAP 3.8
//! database that both COLMAP's mapper and ours read.

pub mod db_retrieval;
pub mod lighterglue;
pub mod mask;
pub mod mnn;
pub mod pairs;
pub mod sample;
pub mod stage;
pub mod verify;
pub mod weights;
pub mod xfeat;
