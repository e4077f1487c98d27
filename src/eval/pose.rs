//! Pose metrics of an estimate against a reference: robust Sim(3) alignment of camera centres,
//! rotation and centre errors, ATE, and relative-pose AUC (SPEC §7).

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::{
    centre, pose_from_rotation_centre, rms_spread, robust_umeyama, Sim3, Sim3Error,
};

#[derive(Clone, Debug)]
pub struct PoseMetricsOptions {
    /// Inlier distance of the robust centre alignment, as a fraction of the reference's extent
    /// (its centres' RMS distance to their mean). 0.1 tolerates a few badly placed cameras.
    pub alignment_inlier_fraction: f64,
    /// AUC thresholds in degrees (GLOMAP reports 1, 3, 5, 10).
    pub auc_thresholds_deg: Vec<f64>,
    /// Seed of the robust alignment.
    pub seed: u64,
}

impl Default for PoseMetricsOptions {
    fn default() -> Self {
        PoseMetricsOptions {
            alignment_inlier_fraction: 0.1,
            auc_thresholds_deg: vec![1.0, 3.0, 5.0, 10.0],
            seed: 0,
        }
    }
}

/// Mean, median and max of a list of errors.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Stats {
    pub mean: f64,
    pub median: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(values: &[f64]) -> Stats {
        if values.is_empty() {
            return Stats::default();
        }
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        let median = if n % 2 == 1 {
            sorted[n / 2]
        } else {
            0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
        };
        Stats {
            mean: sorted.iter().sum::<f64>() / n as f64,
            median,
            max: sorted[n - 1],
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct PoseComparison {
    /// Images in the reference, and how many of them the estimate has.
    pub reference_images: usize,
    pub matched_images: usize,
    /// Scale of the alignment (estimate units → reference units).
    pub alignment_scale: f64,
    pub alignment_inliers: usize,
    pub rotation_error_deg: Stats,
    /// Centre errors in reference units after alignment.
    pub centre_error: Stats,
    /// Root mean square of the centre errors (absolute trajectory error).
    pub ate: f64,
    /// Relative-pose AUC in [0, 1] at each threshold: (threshold in degrees, AUC). Image pairs the
    /// estimate lacks count as failures.
    pub auc: Vec<(f64, f64)>,
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let denominator = a.norm() * b.norm();
    if denominator <= f64::MIN_POSITIVE {
        return 180.0;
    }
    (a.dot(b) / denominator)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Applies a world similarity to a camera pose: `world' = sim3(world)`.
pub fn transform_pose(sim3: &Sim3, cam_from_world: &Isometry3<f64>) -> Isometry3<f64> {
    let rotation = cam_from_world.rotation * sim3.rotation.inverse();
    pose_from_rotation_centre(rotation, &sim3.transform_point(&centre(cam_from_world)))
}

/// Area under the recall curve of `errors` up to `threshold`, divided by `threshold`. The recall
/// curve is the step function `fraction of errors ≤ e`, integrated exactly:
/// `(1/n) Σ max(0, threshold − e_k) / threshold`. Infinite errors (missing pairs) add nothing.
pub fn auc(errors: &[f64], threshold: f64) -> f64 {
    if errors.is_empty() || threshold <= 0.0 {
        return 0.0;
    }
    let area: f64 = errors.iter().map(|&e| (threshold - e).max(0.0)).sum();
    area / (errors.len() as f64 * threshold)
}

/// Why two pose sets could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum PoseComparisonError {
    /// "Need 3 point pairs, got 0" named the alignment's arithmetic, not the real problem: a
    /// reference of another scene, or images named otherwise.
    #[error(
        "only {matched} of the {reference} reference images share a name with the {estimate} \
         images compared (3 are needed): is the reference of another scene?"
    )]
    TooFewCommonImages {
        matched: usize,
        reference: usize,
        estimate: usize,
    },
    #[error(transparent)]
    Alignment(#[from] Sim3Error),
}

/// Compares estimated poses with reference poses of the same images (matched by key, e.g. name).
pub fn compare_poses<K: Ord + Clone>(
    reference: &[(K, Isometry3<f64>)],
    estimate: &[(K, Isometry3<f64>)],
    options: &PoseMetricsOptions,
) -> Result<PoseComparison, PoseComparisonError> {
    let estimate_by_key: std::collections::BTreeMap<&K, &Isometry3<f64>> =
        estimate.iter().map(|(k, p)| (k, p)).collect();
    let matched: Vec<(&Isometry3<f64>, &Isometry3<f64>)> = reference
        .iter()
        .filter_map(|(k, r)| estimate_by_key.get(k).map(|e| (r, *e)))
        .collect();
    if matched.len() < 3 {
        return Err(PoseComparisonError::TooFewCommonImages {
            matched: matched.len(),
            reference: reference.len(),
            estimate: estimate.len(),
        });
    }

    let reference_centres: Vec<Point3<f64>> = matched.iter().map(|(r, _)| centre(r)).collect();
    let estimate_centres: Vec<Point3<f64>> = matched.iter().map(|(_, e)| centre(e)).collect();
    let extent = rms_spread(&reference_centres);
    let (sim3, inliers) = robust_umeyama(
        &estimate_centres,
        &reference_centres,
        true,
        options.alignment_inlier_fraction * extent,
        options.seed,
    )?;

    let aligned: Vec<Isometry3<f64>> = matched
        .iter()
        .map(|(_, e)| transform_pose(&sim3, e))
        .collect();
    let rotation_errors: Vec<f64> = matched
        .iter()
        .zip(&aligned)
        .map(|((r, _), a)| r.rotation.angle_to(&a.rotation).to_degrees())
        .collect();
    let centre_errors: Vec<f64> = reference_centres
        .iter()
        .zip(&aligned)
        .map(|(c, a)| (centre(a) - c).norm())
        .collect();
    let ate = (centre_errors.iter().map(|e| e * e).sum::<f64>()
        / centre_errors.len().max(1) as f64)
        .sqrt();

    // Relative poses are gauge-free: no alignment needed. Pairs over all reference images.
    let mut pair_errors = Vec::new();
    for (i, (key_i, ref_i)) in reference.iter().enumerate() {
        for (key_j, ref_j) in &reference[i + 1..] {
            let error = match (estimate_by_key.get(key_i), estimate_by_key.get(key_j)) {
                (Some(est_i), Some(est_j)) => relative_pose_error_deg(ref_i, ref_j, est_i, est_j),
                _ => f64::INFINITY,
            };
            pair_errors.push(error);
        }
    }
    let auc = options
        .auc_thresholds_deg
        .iter()
        .map(|&t| (t, auc(&pair_errors, t)))
        .collect();

    Ok(PoseComparison {
        reference_images: reference.len(),
        matched_images: matched.len(),
        alignment_scale: sim3.scale,
        alignment_inliers: inliers.iter().filter(|&&b| b).count(),
        rotation_error_deg: Stats::of(&rotation_errors),
        centre_error: Stats::of(&centre_errors),
        ate,
        auc,
    })
}

/// max(rotation error, translation-direction error) of the relative pose j-from-i, in degrees.
fn relative_pose_error_deg(
    ref_i: &Isometry3<f64>,
    ref_j: &Isometry3<f64>,
    est_i: &Isometry3<f64>,
    est_j: &Isometry3<f64>,
) -> f64 {
    let ref_j_from_i = ref_j * ref_i.inverse();
    let est_j_from_i = est_j * est_i.inverse();
    let rotation_error = ref_j_from_i
        .rotation
        .angle_to(&est_j_from_i.rotation)
        .to_degrees();
    let translation_error = angle_deg(
        &ref_j_from_i.translation.vector,
        &est_j_from_i.translation.vector,
    );
    rotation_error.max(translation_error)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn ring_of_cameras(n: usize) -> Vec<(usize, Isometry3<f64>)> {
        (0..n)
            .map(|i| {
                let angle = i as f64 / n as f64 * std::f64::consts::TAU;
                let centre =
                    Point3::new(4.0 * angle.cos(), 4.0 * angle.sin(), 0.5 * (i % 3) as f64);
                let world_from_cam =
                    Isometry3::face_towards(&centre, &Point3::origin(), &Vector3::z());
                (i, world_from_cam.inverse())
            })
            .collect()
    }

    #[test]
    fn a_similar_copy_has_zero_error_and_full_auc() {
        let reference = ring_of_cameras(12);
        let sim3 = Sim3 {
            scale: 3.0,
            rotation: UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            translation: Vector3::new(5.0, 1.0, -2.0),
        };
        let estimate: Vec<_> = reference
            .iter()
            .map(|(k, p)| (*k, transform_pose(&sim3, p)))
            .collect();
        let result = compare_poses(&reference, &estimate, &PoseMetricsOptions::default()).unwrap();
        assert_eq!(result.matched_images, 12);
        assert!((result.alignment_scale - 1.0 / 3.0).abs() < 1e-9);
        assert!(result.rotation_error_deg.max < 1e-6 && result.ate < 1e-9);
        assert!(result.auc.iter().all(|&(_, a)| (a - 1.0).abs() < 1e-6));
    }

    #[test]
    fn fewer_than_three_common_images_say_so() {
        let reference = ring_of_cameras(5);
        let estimate: Vec<_> = reference.iter().map(|(k, p)| (k + 3, *p)).collect();
        let error = compare_poses(&reference, &estimate, &PoseMetricsOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            error.starts_with("only 2 of the 5 reference images share a name with the 5 images"),
            "{error}"
        );
    }

    #[test]
    fn a_rotated_camera_and_a_missing_one_show_in_the_metrics() {
        let reference = ring_of_cameras(10);
        let mut estimate = reference.clone();
        estimate.pop();
        let tilt = UnitQuaternion::from_euler_angles(0.0, 2f64.to_radians(), 0.0);
        // Turn camera 0 about its own centre.
        estimate[0].1 =
            pose_from_rotation_centre(tilt * estimate[0].1.rotation, &centre(&estimate[0].1));
        let result = compare_poses(&reference, &estimate, &PoseMetricsOptions::default()).unwrap();
        assert_eq!(result.matched_images, 9);
        assert!((result.rotation_error_deg.max - 2.0).abs() < 1e-3);
        // 9 of 45 pairs lack camera 9; 8 more involve the tilted camera (error ≈ 2° > 1°).
        let auc_1 = result.auc[0].1;
        assert!(
            auc_1 < 1.0 - 17.0 / 45.0 + 1e-9 && auc_1 > 0.5,
            "AUC@1 = {auc_1}"
        );
    }

    #[test]
    fn auc_integrates_the_step_recall_curve() {
        assert!((auc(&[0.0, 0.5, f64::INFINITY, 2.0], 1.0) - (1.0 + 0.5) / 4.0).abs() < 1e-12);
        assert_eq!(auc(&[], 1.0), 0.0);
        assert_eq!(
            Stats::of(&[3.0, 1.0, 2.0, 10.0]),
            Stats {
                mean: 4.0,
                median: 2.5,
                max: 10.0
            }
        );
    }
}
