//! Similarity transforms and their closed-form least-squares estimate (Umeyama 1991).

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};

use super::ransac::{ransac, Estimator, RansacOptions};

/// `target = scale · rotation · source + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sim3 {
    pub scale: f64,
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Sim3Error {
    #[error("need at least 3 point pairs for a similarity transform, got {0}")]
    TooFewPoints(usize),
    #[error("source and target point lists differ in length ({0} vs {1})")]
    LengthMismatch(usize, usize),
    #[error("the source points are degenerate (all coincident or collinear)")]
    Degenerate,
}

impl Sim3 {
    pub fn identity() -> Self {
        Sim3 {
            scale: 1.0,
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    pub fn transform_point(&self, point: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.scale * (self.rotation * point.coords) + self.translation)
    }
}

/// Least-squares similarity (or rigid, when `with_scale` is false) taking `source` onto `target`.
///
/// Umeyama, "Least-squares estimation of transformation parameters between two point patterns",
/// PAMI 1991: SVD of the cross-covariance with the reflection fix-up on the smallest singular value.
pub fn umeyama(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    with_scale: bool,
) -> Result<Sim3, Sim3Error> {
    if source.len() != target.len() {
        return Err(Sim3Error::LengthMismatch(source.len(), target.len()));
    }
    let n = source.len();
    if n < 3 {
        return Err(Sim3Error::TooFewPoints(n));
    }
    let inv_n = 1.0 / n as f64;
    let mean =
        |points: &[Point3<f64>]| points.iter().map(|p| p.coords).sum::<Vector3<f64>>() * inv_n;
    let (mean_source, mean_target) = (mean(source), mean(target));

    let mut covariance = Matrix3::zeros();
    let mut source_variance = 0.0;
    for (s, t) in source.iter().zip(target) {
        let (ds, dt) = (s.coords - mean_source, t.coords - mean_target);
        covariance += dt * ds.transpose();
        source_variance += ds.norm_squared();
    }
    covariance *= inv_n;
    source_variance *= inv_n;
    if source_variance <= f64::EPSILON * (1.0 + mean_source.norm_squared()) {
        return Err(Sim3Error::Degenerate);
    }

    let svd = covariance.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(Sim3Error::Degenerate);
    };
    let singular = svd.singular_values;
    // Two vanishing singular values: the points are collinear and the rotation about the line is free.
    let mut sorted = [singular[0], singular[1], singular[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if sorted[1] <= 1e-12 * sorted[0].max(f64::MIN_POSITIVE) {
        return Err(Sim3Error::Degenerate);
    }
    let mut signs = Vector3::new(1.0, 1.0, 1.0);
    if (u.determinant() * v_t.determinant()) < 0.0 {
        // Flip the axis of the smallest singular value to get a proper rotation.
        let smallest = (0..3)
            .min_by(|&a, &b| singular[a].total_cmp(&singular[b]))
            .unwrap_or(2);
        signs[smallest] = -1.0;
    }
    let rotation_matrix = u * Matrix3::from_diagonal(&signs) * v_t;
    let scale = if with_scale {
        singular.dot(&signs) / source_variance
    } else {
        1.0
    };
    let rotation = UnitQuaternion::from_matrix(&rotation_matrix);
    let translation = mean_target - scale * (rotation * mean_source);
    Ok(Sim3 {
        scale,
        rotation,
        translation,
    })
}

/// Point pairs (source, target) for a robust similarity fit.
struct Sim3Estimator {
    with_scale: bool,
}

impl Estimator for Sim3Estimator {
    type Sample = (Point3<f64>, Point3<f64>);
    type Model = Sim3;
    const MIN_SAMPLES: usize = 3;

    fn estimate(&self, pairs: &[&Self::Sample]) -> Vec<Sim3> {
        let (source, target): (Vec<_>, Vec<_>) = pairs.iter().map(|(s, t)| (*s, *t)).unzip();
        umeyama(&source, &target, self.with_scale)
            .into_iter()
            .collect()
    }

    fn residuals(&self, model: &Sim3, pairs: &[Self::Sample], residuals: &mut [f64]) {
        for ((source, target), r) in pairs.iter().zip(residuals) {
            *r = (model.transform_point(source) - target).norm_squared();
        }
    }

    fn refine(&self, _model: &Sim3, inliers: &[&Self::Sample]) -> Option<Sim3> {
        self.estimate(inliers).pop()
    }
}

/// [`umeyama`] inside MSAC: robust to wrong correspondences (e.g. badly registered cameras).
/// `max_error` is the inlier distance in the target's units. Returns the transform and inlier mask.
pub fn robust_umeyama(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    with_scale: bool,
    max_error: f64,
    seed: u64,
) -> Result<(Sim3, Vec<bool>), Sim3Error> {
    if source.len() != target.len() {
        return Err(Sim3Error::LengthMismatch(source.len(), target.len()));
    }
    let pairs: Vec<_> = source.iter().copied().zip(target.iter().copied()).collect();
    let options = RansacOptions {
        max_error,
        min_trials: 100,
        max_trials: 10_000,
        seed,
        ..Default::default()
    };
    match ransac(&Sim3Estimator { with_scale }, &pairs, &options) {
        Some(report) => Ok((report.model, report.inliers)),
        // No minimal sample gave a model: report why on the whole set.
        None => umeyama(source, target, with_scale).map(|sim3| (sim3, vec![true; pairs.len()])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.gen_range(-5.0..5.0),
                    rng.gen_range(-5.0..5.0),
                    rng.gen_range(-5.0..5.0),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_similarity_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let truth = Sim3 {
            scale: 2.5,
            rotation: UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
            translation: Vector3::new(1.0, -2.0, 0.5),
        };
        let source = random_points(&mut rng, 20);
        let target: Vec<_> = source.iter().map(|p| truth.transform_point(p)).collect();
        let estimate = umeyama(&source, &target, true).unwrap();
        assert!((estimate.scale - truth.scale).abs() < 1e-12);
        assert!(estimate.rotation.angle_to(&truth.rotation) < 1e-12);
        assert!((estimate.translation - truth.translation).norm() < 1e-11);
        let rigid = umeyama(&source, &source, false).unwrap();
        assert!(rigid.rotation.angle() < 1e-12 && rigid.scale == 1.0);
    }

    #[test]
    fn a_mirror_image_still_gives_a_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let source = random_points(&mut rng, 10);
        let mirrored: Vec<_> = source.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let estimate = umeyama(&source, &mirrored, true).unwrap();
        assert!(
            (estimate
                .rotation
                .to_rotation_matrix()
                .matrix()
                .determinant()
                - 1.0)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn robust_fit_ignores_wrong_correspondences() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let truth = Sim3 {
            scale: 0.5,
            rotation: UnitQuaternion::from_euler_angles(-0.4, 0.2, 1.0),
            translation: Vector3::new(3.0, 0.0, -1.0),
        };
        let source = random_points(&mut rng, 40);
        let mut target: Vec<_> = source.iter().map(|p| truth.transform_point(p)).collect();
        for t in target.iter_mut().step_by(4) {
            *t += Vector3::new(10.0, -7.0, 4.0);
        }
        let (estimate, inliers) = robust_umeyama(&source, &target, true, 0.01, 1).unwrap();
        assert!((estimate.scale - 0.5).abs() < 1e-9);
        assert!(estimate.rotation.angle_to(&truth.rotation) < 1e-9);
        assert_eq!(inliers.iter().filter(|&&b| !b).count(), 10);
        let plain = umeyama(&source, &target, true).unwrap();
        assert!(
            plain.rotation.angle_to(&truth.rotation) > 1e-3,
            "outliers do move a plain fit"
        );
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = Point3::new(1.0, 2.0, 3.0);
        assert_eq!(
            umeyama(&[p; 2], &[p; 2], true),
            Err(Sim3Error::TooFewPoints(2))
        );
        assert_eq!(umeyama(&[p; 4], &[p; 4], true), Err(Sim3Error::Degenerate));
        let line: Vec<_> = (0..5).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert_eq!(umeyama(&line, &line, true), Err(Sim3Error::Degenerate));
        assert_eq!(
            umeyama(&[p; 3], &[p; 4], true),
            Err(Sim3Error::LengthMismatch(3, 4))
        );
    }
}
