//! Robust estimation: MSAC in the style of COLMAP's estimators (a minimal solver, residuals, an
//! optional least-squares refinement on the inliers), with adaptive stopping and a seeded sampler.

use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A model estimator for [`ransac`]. Residuals are *squared* errors, compared with `max_error²`.
pub trait Estimator {
    type Sample;
    type Model: Clone;
    /// Samples the minimal solver takes.
    const MIN_SAMPLES: usize;
    /// Zero or more models through exactly `MIN_SAMPLES` samples.
    fn estimate(&self, samples: &[&Self::Sample]) -> Vec<Self::Model>;
    /// Squared residual of each sample under `model`, written into `residuals`.
    fn residuals(&self, model: &Self::Model, samples: &[Self::Sample], residuals: &mut [f64]);
    /// The MSAC score of `model`, `(Σ min(r², threshold), inliers)`, or `None` when it is not
    /// below `bound` (the best score so far: the model cannot win). `residuals` is scratch space
    /// of `samples.len()`. The default scores all residuals; an estimator may stop summing once
    /// the partial cost reaches `bound` (every term is ≥ 0), which changes nothing but the time
    /// as long as it sums in the same order.
    fn bounded_score(
        &self,
        model: &Self::Model,
        samples: &[Self::Sample],
        threshold: f64,
        bound: f64,
        residuals: &mut [f64],
    ) -> Option<(f64, usize)> {
        self.residuals(model, samples, residuals);
        let (cost, count) = msac_score(residuals, threshold);
        (cost < bound).then_some((cost, count))
    }
    /// A refined model from all inliers (least squares); `None` keeps the minimal one.
    fn refine(&self, _model: &Self::Model, _inliers: &[&Self::Sample]) -> Option<Self::Model> {
        None
    }
}

/// MSAC options; defaults are COLMAP's `RANSACOptions`.
#[derive(Clone, Debug)]
pub struct RansacOptions {
    /// Inlier threshold, in the residual's unit (not squared).
    pub max_error: f64,
    /// Probability that at least one sample is outlier-free when stopping (COLMAP: 0.9999).
    pub confidence: f64,
    /// Bounds on the number of trials (COLMAP: 1000 and 100000; GLOMAP's relative pose uses these).
    pub min_trials: usize,
    pub max_trials: usize,
    /// Seed of the sampler: the same seed gives the same model.
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        RansacOptions {
            max_error: 1.0,
            confidence: 0.9999,
            min_trials: 1000,
            max_trials: 100_000,
            seed: 0,
        }
    }
}

/// The best model and its inliers.
#[derive(Clone, Debug)]
pub struct RansacReport<M> {
    pub model: M,
    /// `inliers[i]` is true when sample i's residual is within `max_error`.
    pub inliers: Vec<bool>,
    pub num_inliers: usize,
    pub trials: usize,
}

/// Trials needed so that, with inlier ratio `ratio`, an all-inlier sample was drawn with `confidence`.
fn required_trials(ratio: f64, min_samples: usize, confidence: f64) -> usize {
    let all_inliers = ratio.powi(min_samples as i32);
    if all_inliers >= 1.0 - f64::EPSILON {
        return 0;
    }
    if all_inliers <= f64::MIN_POSITIVE {
        return usize::MAX;
    }
    let trials = (1.0 - confidence).ln() / (1.0 - all_inliers).ln();
    if trials.is_finite() {
        trials.ceil() as usize
    } else {
        usize::MAX
    }
}

/// `(Σ min(r, threshold), count of r ≤ threshold)` over squared residuals, summed in order.
pub fn msac_score(residuals: &[f64], threshold: f64) -> (f64, usize) {
    residuals.iter().fold((0.0, 0), |(cost, count), &r| {
        if r <= threshold {
            (cost + r, count + 1)
        } else {
            (cost + threshold, count)
        }
    })
}

/// [`msac_score`] of the squared residuals `residual(sample)` in sample order, stopping with
/// `None` once the partial cost reaches `bound` (every term is ≥ 0, so the model cannot win):
/// the early exit [`Estimator::bounded_score`] may take.
pub fn bounded_msac_score<S>(
    samples: &[S],
    threshold: f64,
    bound: f64,
    residual: impl Fn(&S) -> f64,
) -> Option<(f64, usize)> {
    let (mut cost, mut count) = (0.0, 0);
    for sample in samples {
        let r = residual(sample);
        if r <= threshold {
            cost += r;
            count += 1;
        } else {
            cost += threshold;
        }
        if cost >= bound {
            return None;
        }
    }
    Some((cost, count))
}

/// MSAC: the model minimizing Σ min(r², max_error²), then refined on its inliers.
/// `None` when there are fewer samples than the minimal solver needs or no trial gave a model.
pub fn ransac<E: Estimator>(
    estimator: &E,
    samples: &[E::Sample],
    options: &RansacOptions,
) -> Option<RansacReport<E::Model>> {
    let n = samples.len();
    if n < E::MIN_SAMPLES || E::MIN_SAMPLES == 0 {
        return None;
    }
    let threshold = options.max_error * options.max_error;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut residuals = vec![0.0; n];
    let score = |residuals: &[f64]| msac_score(residuals, threshold);

    let mut best: Option<(E::Model, f64, usize)> = None;
    let mut max_trials = options.max_trials;
    let mut trials = 0;
    while trials < max_trials {
        trials += 1;
        let chosen: Vec<&E::Sample> = sample(&mut rng, n, E::MIN_SAMPLES)
            .into_iter()
            .map(|i| &samples[i])
            .collect();
        for model in estimator.estimate(&chosen) {
            let bound = best
                .as_ref()
                .map_or(f64::INFINITY, |(_, best_cost, _)| *best_cost);
            if let Some((cost, count)) =
                estimator.bounded_score(&model, samples, threshold, bound, &mut residuals)
            {
                best = Some((model, cost, count));
                let needed =
                    required_trials(count as f64 / n as f64, E::MIN_SAMPLES, options.confidence);
                max_trials = needed.clamp(options.min_trials, options.max_trials);
            }
        }
        if n == E::MIN_SAMPLES {
            break; // every trial would draw the same sample
        }
    }

    let (mut model, cost, _) = best?;
    estimator.residuals(&model, samples, &mut residuals);
    let inlier_samples: Vec<&E::Sample> = samples
        .iter()
        .zip(&residuals)
        .filter(|(_, &r)| r <= threshold)
        .map(|(s, _)| s)
        .collect();
    if let Some(refined) = estimator.refine(&model, &inlier_samples) {
        let mut refined_residuals = vec![0.0; n];
        estimator.residuals(&refined, samples, &mut refined_residuals);
        let (refined_cost, _) = score(&refined_residuals);
        if refined_cost <= cost {
            model = refined;
            residuals = refined_residuals;
        }
    }
    let inliers: Vec<bool> = residuals.iter().map(|&r| r <= threshold).collect();
    let num_inliers = inliers.iter().filter(|&&b| b).count();
    Some(RansacReport {
        model,
        inliers,
        num_inliers,
        trials,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// A 2D line y = a x + b through two points.
    struct LineEstimator;

    impl Estimator for LineEstimator {
        type Sample = (f64, f64);
        type Model = (f64, f64);
        const MIN_SAMPLES: usize = 2;
        fn estimate(&self, s: &[&(f64, f64)]) -> Vec<(f64, f64)> {
            let ((x0, y0), (x1, y1)) = (*s[0], *s[1]);
            if (x1 - x0).abs() < 1e-12 {
                return vec![];
            }
            let a = (y1 - y0) / (x1 - x0);
            vec![(a, y0 - a * x0)]
        }
        fn residuals(&self, &(a, b): &(f64, f64), samples: &[(f64, f64)], out: &mut [f64]) {
            for ((x, y), r) in samples.iter().zip(out) {
                *r = (y - (a * x + b)).powi(2);
            }
        }
    }

    #[test]
    fn finds_the_line_among_40_percent_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let samples: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let x = i as f64 * 0.1;
                if i % 5 < 2 {
                    (x, rng.gen_range(-50.0..50.0))
                } else {
                    (x, 2.0 * x - 1.0 + rng.gen_range(-0.05..0.05))
                }
            })
            .collect();
        let options = RansacOptions {
            max_error: 0.1,
            ..Default::default()
        };
        let report = ransac(&LineEstimator, &samples, &options).unwrap();
        assert!((report.model.0 - 2.0).abs() < 0.01 && (report.model.1 + 1.0).abs() < 0.1);
        assert!(report.num_inliers >= 120, "{} inliers", report.num_inliers);
        assert!(report.trials >= options.min_trials && report.trials < options.max_trials);
        let again = ransac(&LineEstimator, &samples, &options).unwrap();
        assert_eq!(report.inliers, again.inliers, "same seed, same result");
    }

    #[test]
    fn too_few_samples_gives_none() {
        assert!(ransac(&LineEstimator, &[(0.0, 1.0)], &RansacOptions::default()).is_none());
    }

    #[test]
    fn trial_count_follows_the_inlier_ratio() {
        assert_eq!(required_trials(1.0, 5, 0.9999), 0);
        assert!(required_trials(0.5, 5, 0.9999) > required_trials(0.8, 5, 0.9999));
        assert_eq!(required_trials(0.0, 5, 0.9999), usize::MAX);
    }
}
