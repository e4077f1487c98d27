//! Relative pose of every matched image pair (SPEC §2.1): five-point MSAC on Sampson error with a
//! pixel threshold scaled into normalized coordinates, cheirality on the inliers, and the
//! view-graph filter on inlier count and ratio.

use nalgebra::{Isometry3, Matrix3, Vector2};
use rayon::prelude::*;
use serde::Serialize;

use crate::camera::Camera;
use crate::geometry::essential::{pose_from_essential, squared_sampson_error};
use crate::geometry::triangulation::triangulate_two_view;
use crate::geometry::{ransac, Correspondence, EssentialEstimator, RansacOptions};

/// Matches between two images: keypoint index in image `i`, keypoint index in image `j`.
#[derive(Clone, Debug)]
pub struct ImagePair {
    pub i: usize,
    pub j: usize,
    pub matches: Vec<(u32, u32)>,
    /// COLMAP's verification found a homography explaining the inliers (PLANAR, PANORAMIC or
    /// PLANAR_OR_PANORAMIC): the relative pose from the essential matrix is then ambiguous (a
    /// planar scene admits two poses, a pure rotation no baseline), see [`super::view_graph`].
    pub ambiguous: bool,
    /// COLMAP's fundamental matrix of the pair in pixels, oriented so that x_jᵀ·F·x_i = 0 (None
    /// when the database has none, e.g. raw matches). Used to calibrate unknown focal lengths
    /// ([`super::focal_calibration`]).
    pub fundamental: Option<Matrix3<f64>>,
}

#[derive(Clone, Debug)]
pub struct RelativePoseOptions {
    /// Sampson inlier threshold in pixels, scaled by ½(1/f_i + 1/f_j) (GLOMAP: 1 px).
    pub max_error_px: f64,
    /// Pairs with fewer inliers are dropped from the view graph. GLOMAP: 30; *chosen*: 15,
    /// COLMAP's floor for a verified pair (`TwoViewGeometry` `min_num_inliers`). Object-centric
    /// sets of few features keep their view graph in one piece: measured (release,
    /// 2026-12-19, `sfm_speed default,rpmin15`), nerf-chair 13 → 40 of 40 images registered
    /// (1.17° mean from the exact poses), without its focal prior 11 → 40 (0.81°), where COLMAP
    /// registers 18; ET 0.29° → 0.03° from COLMAP's model, statue, british_museum, sacre-coeur
    /// and lund within 0.03° of before.
    pub min_inliers: usize,
    /// Pairs with a lower inlier ratio are dropped (GLOMAP: 0.25).
    pub min_inlier_ratio: f64,
    /// MSAC trial bounds (COLMAP's defaults) and seed.
    pub min_trials: usize,
    pub max_trials: usize,
    pub seed: u64,
}

impl Default for RelativePoseOptions {
    fn default() -> Self {
        RelativePoseOptions {
            max_error_px: 1.0,
            min_inliers: 15,
            min_inlier_ratio: 0.25,
            min_trials: 100,
            max_trials: 10_000,
            seed: 0,
        }
    }
}

/// Why a pair left the view graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum PairRejection {
    /// Fewer matches than the five-point solver needs, or no model was found.
    NoModel,
    TooFewInliers,
    LowInlierRatio,
    /// A match names a keypoint index the image does not have.
    BadKeypointIndex,
}

/// A verified pair: its relative pose and inlier matches.
#[derive(Clone, Debug)]
pub struct RelativePose {
    pub i: usize,
    pub j: usize,
    /// `cam_j_from_cam_i`, translation of unit length.
    pub cam_j_from_cam_i: Isometry3<f64>,
    pub inlier_matches: Vec<(u32, u32)>,
    pub inlier_ratio: f64,
    /// Copied from [`ImagePair::ambiguous`].
    pub ambiguous: bool,
}

/// Estimates one pair. `keypoints_*` are pixel positions; the cameras turn them into normalized
/// coordinates (undistorting), so distortion does not bias the essential matrix.
pub fn estimate_pair(
    camera_i: &Camera,
    camera_j: &Camera,
    keypoints_i: &[Vector2<f64>],
    keypoints_j: &[Vector2<f64>],
    pair: &ImagePair,
    options: &RelativePoseOptions,
) -> Result<RelativePose, PairRejection> {
    // Fewer matches than the inlier floor can never pass it: skip the MSAC (whose trial count
    // is largest exactly for such small, low-ratio pairs). A bad index still reports as such.
    let in_range =
        |&(a, b): &(u32, u32)| (a as usize) < keypoints_i.len() && (b as usize) < keypoints_j.len();
    if pair.matches.len() < options.min_inliers && pair.matches.iter().all(in_range) {
        return Err(PairRejection::TooFewInliers);
    }
    let mut correspondences = Vec::with_capacity(pair.matches.len());
    for &(a, b) in &pair.matches {
        let (Some(pa), Some(pb)) = (keypoints_i.get(a as usize), keypoints_j.get(b as usize))
        else {
            return Err(PairRejection::BadKeypointIndex);
        };
        correspondences.push(Correspondence {
            x1: camera_i.image_to_normalized(*pa),
            x2: camera_j.image_to_normalized(*pb),
        });
    }
    let max_error =
        options.max_error_px * 0.5 * (1.0 / camera_i.mean_focal() + 1.0 / camera_j.mean_focal());
    let ransac_options = RansacOptions {
        max_error,
        min_trials: options.min_trials,
        max_trials: options.max_trials,
        // Decorrelate pairs while staying reproducible.
        seed: options.seed ^ ((pair.i as u64) << 32 | pair.j as u64),
        ..Default::default()
    };
    let report = ransac(&EssentialEstimator, &correspondences, &ransac_options)
        .ok_or(PairRejection::NoModel)?;

    let threshold = max_error * max_error;
    let candidates: Vec<usize> = (0..correspondences.len())
        .filter(|&k| squared_sampson_error(&report.model, &correspondences[k]) <= threshold)
        .collect();
    let candidate_refs: Vec<&Correspondence> =
        candidates.iter().map(|&k| &correspondences[k]).collect();
    let (cam_j_from_cam_i, _) = pose_from_essential(&report.model, &candidate_refs);
    // Re-score: an inlier must also triangulate in front of both cameras.
    let inlier_matches: Vec<(u32, u32)> = candidates
        .iter()
        .filter(|&&k| {
            let c = &correspondences[k];
            triangulate_two_view(&cam_j_from_cam_i, &c.x1, &c.x2)
                .is_some_and(|p| p.z > 0.0 && (cam_j_from_cam_i * p).z > 0.0)
        })
        .map(|&k| pair.matches[k])
        .collect();
    let inlier_ratio = inlier_matches.len() as f64 / pair.matches.len().max(1) as f64;
    if inlier_matches.len() < options.min_inliers {
        return Err(PairRejection::TooFewInliers);
    }
    if inlier_ratio < options.min_inlier_ratio {
        return Err(PairRejection::LowInlierRatio);
    }
    Ok(RelativePose {
        i: pair.i,
        j: pair.j,
        cam_j_from_cam_i,
        inlier_matches,
        inlier_ratio,
        ambiguous: pair.ambiguous,
    })
}

/// All pairs in parallel; each entry is the pair's pose or why it was rejected.
pub fn estimate_relative_poses(
    cameras: &[&Camera],
    keypoints: &[Vec<Vector2<f64>>],
    pairs: &[ImagePair],
    options: &RelativePoseOptions,
) -> Vec<Result<RelativePose, PairRejection>> {
    pairs
        .par_iter()
        .map(|pair| {
            match (
                cameras.get(pair.i),
                cameras.get(pair.j),
                keypoints.get(pair.i),
                keypoints.get(pair.j),
            ) {
                (Some(ci), Some(cj), Some(ki), Some(kj)) => {
                    estimate_pair(ci, cj, ki, kj, pair, options)
                }
                _ => Err(PairRejection::BadKeypointIndex),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use crate::ids::CameraId;
    use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn recovers_a_distorted_pair_and_rejects_a_random_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let camera = Camera::new(
            CameraId(1),
            CameraModel::SimpleRadial,
            640,
            480,
            vec![520.0, 320.0, 240.0, -0.05],
        )
        .unwrap();
        let cam_j_from_cam_i = Isometry3::from_parts(
            Translation3::from(Vector3::new(-1.0, 0.1, 0.1).normalize()),
            UnitQuaternion::from_euler_angles(0.02, 0.15, -0.03),
        );
        let (mut ki, mut kj) = (Vec::new(), Vec::new());
        while ki.len() < 300 {
            let p = Point3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-1.5..1.5),
                rng.gen_range(4.0..9.0),
            );
            let (Some(a), Some(b)) = (
                camera.project(p.coords),
                camera.project((cam_j_from_cam_i * p).coords),
            ) else {
                continue;
            };
            let mut noise = || Vector2::new(rng.gen_range(-0.5..0.5), rng.gen_range(-0.5..0.5));
            ki.push(a + noise());
            kj.push(b + noise());
        }
        // 30% of the matches are wrong.
        let matches: Vec<(u32, u32)> = (0..300u32)
            .map(|k| {
                if k % 10 < 3 {
                    (k, (k * 7 + 13) % 300)
                } else {
                    (k, k)
                }
            })
            .collect();
        let pair = ImagePair {
            i: 0,
            j: 1,
            matches,
            ambiguous: false,
            fundamental: None,
        };
        let pose = estimate_pair(
            &camera,
            &camera,
            &ki,
            &kj,
            &pair,
            &RelativePoseOptions::default(),
        )
        .unwrap();
        let rotation_error = pose
            .cam_j_from_cam_i
            .rotation
            .angle_to(&cam_j_from_cam_i.rotation)
            .to_degrees();
        let direction_error = pose
            .cam_j_from_cam_i
            .translation
            .vector
            .angle(&cam_j_from_cam_i.translation.vector)
            .to_degrees();
        assert!(
            rotation_error < 0.1 && direction_error < 1.0,
            "{rotation_error}° {direction_error}°"
        );
        assert!(
            (195..=215).contains(&pose.inlier_matches.len()),
            "{} inliers",
            pose.inlier_matches.len()
        );

        let shuffled = ImagePair {
            i: 0,
            j: 1,
            matches: (0..300u32).map(|k| (k, (k * 7 + 13) % 300)).collect(),
            ambiguous: false,
            fundamental: None,
        };
        let rejected = estimate_pair(
            &camera,
            &camera,
            &ki,
            &kj,
            &shuffled,
            &RelativePoseOptions::default(),
        );
        assert!(matches!(
            rejected,
            Err(PairRejection::TooFewInliers | PairRejection::LowInlierRatio)
        ));
        // Fewer matches than the inlier floor: rejected without running MSAC.
        let few = ImagePair {
            i: 0,
            j: 1,
            matches: (0..12u32).map(|k| (k, k)).collect(),
            ambiguous: false,
            fundamental: None,
        };
        assert_eq!(
            estimate_pair(
                &camera,
                &camera,
                &ki,
                &kj,
                &few,
                &RelativePoseOptions::default()
            )
            .unwrap_err(),
            PairRejection::TooFewInliers
        );
        let bad = ImagePair {
            i: 0,
            j: 1,
            matches: vec![(0, 999)],
            ambiguous: false,
            fundamental: None,
        };
        assert_eq!(
            estimate_pair(
                &camera,
                &camera,
                &ki,
                &kj,
                &bad,
                &RelativePoseOptions::default()
            )
            .unwrap_err(),
            PairRejection::BadKeypointIndex
        );
    }
}
