//! LO-MSAC: MSAC in which every new best model is re-estimated from its inliers, repeatedly while
//! its inlier set grows (the "local optimization" of Chum, Matas & Kittler 2003), with COLMAP's
//! stopping rule. It is COLMAP's `LORANSAC` as its two-view geometry verification runs it, but
//! scored by MSAC (Σ min(r², max_error²)) like [`super::ransac::ransac`]; COLMAP scores by the
//! inlier count (ties by residual sum). The local estimator is [`Estimator::refine`].

use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::ransac::{Estimator, RansacReport};

/// LO-MSAC options; defaults are COLMAP 3.8's `RANSACOptions` as its feature matcher sets them
/// for geometric verification (`SiftMatchingOptions`).
#[derive(Clone, Debug, PartialEq)]
pub struct LoMsacOptions {
    /// Inlier threshold, in the residual's unit (not squared). COLMAP: 4 px.
    pub max_error: f64,
    /// Probability that an outlier-free sample was drawn when stopping. COLMAP: 0.999.
    pub confidence: f64,
    /// Bounds on the number of trials. COLMAP: 100 and 10000.
    pub min_trials: usize,
    pub max_trials: usize,
    /// The smallest inlier ratio searched for: `max_trials` is lowered to the trials that this
    /// ratio needs (COLMAP's `RANSAC` constructor). COLMAP: 0.25.
    pub min_inlier_ratio: f64,
    /// Multiplier of the adaptive trial count. COLMAP: `dyn_num_trials_multiplier` = 3.
    pub trials_multiplier: f64,
    /// Seed of the sampler: the same seed gives the same model.
    pub seed: u64,
}

impl Default for LoMsacOptions {
    fn default() -> Self {
        LoMsacOptions {
            max_error: 4.0,
            confidence: 0.999,
            min_trials: 100,
            max_trials: 10_000,
            min_inlier_ratio: 0.25,
            trials_multiplier: 3.0,
            seed: 0,
        }
    }
}

/// Local optimization rounds per new best model; COLMAP's `kMaxNumLocalTrials`.
const MAX_LOCAL_ROUNDS: usize = 10;

/// COLMAP's `ComputeNumTrials`: trials so that an all-inlier sample of `sample_size` was drawn
/// with `confidence` at inlier ratio `ratio`, times `multiplier`.
pub fn num_trials(ratio: f64, sample_size: usize, confidence: f64, multiplier: f64) -> usize {
    let nom = 1.0 - confidence;
    if nom <= 0.0 {
        return usize::MAX;
    }
    let denom = 1.0 - ratio.powi(sample_size as i32);
    if denom <= 0.0 {
        return 1;
    }
    let trials = (nom.ln() / denom.ln() * multiplier).ceil();
    if trials.is_finite() && trials >= 0.0 {
        trials.min(usize::MAX as f64) as usize
    } else {
        usize::MAX
    }
}

/// A model with its MSAC cost and inlier count.
struct Scored<M> {
    model: M,
    cost: f64,
    count: usize,
}

/// Refits `best` on its inliers while that lowers the cost and grows the inlier set (COLMAP's
/// recursion: stop once a round adds no inlier).
fn optimize_locally<E: Estimator>(
    estimator: &E,
    samples: &[E::Sample],
    threshold: f64,
    best: &mut Scored<E::Model>,
    residuals: &mut [f64],
) {
    for _ in 0..MAX_LOCAL_ROUNDS {
        estimator.residuals(&best.model, samples, residuals);
        let inliers: Vec<&E::Sample> = samples
            .iter()
            .zip(residuals.iter())
            .filter(|(_, &r)| r <= threshold)
            .map(|(s, _)| s)
            .collect();
        let Some(local) = estimator.refine(&best.model, &inliers) else {
            return;
        };
        let Some((cost, count)) =
            estimator.bounded_score(&local, samples, threshold, best.cost, residuals)
        else {
            return;
        };
        let grew = count > best.count;
        *best = Scored {
            model: local,
            cost,
            count,
        };
        if !grew {
            return;
        }
    }
}

/// LO-MSAC (see the module doc). `None` when there are fewer samples than the minimal solver
/// needs or the best model has fewer inliers than that (COLMAP: `success = false`).
pub fn lo_msac<E: Estimator>(
    estimator: &E,
    samples: &[E::Sample],
    options: &LoMsacOptions,
) -> Option<RansacReport<E::Model>> {
    let n = samples.len();
    if n < E::MIN_SAMPLES || E::MIN_SAMPLES == 0 {
        return None;
    }
    let threshold = options.max_error * options.max_error;
    let trials_for = |ratio: f64| {
        num_trials(
            ratio,
            E::MIN_SAMPLES,
            options.confidence,
            options.trials_multiplier,
        )
    };
    let max_trials = options.max_trials.min(trials_for(options.min_inlier_ratio));
    let mut dynamic_max = max_trials;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut residuals = vec![0.0; n];
    let mut best: Option<Scored<E::Model>> = None;
    let mut trials = 0;
    while trials < max_trials {
        trials += 1;
        let chosen: Vec<&E::Sample> = sample(&mut rng, n, E::MIN_SAMPLES)
            .into_iter()
            .map(|i| &samples[i])
            .collect();
        for model in estimator.estimate(&chosen) {
            let bound = best.as_ref().map_or(f64::INFINITY, |b| b.cost);
            let Some((cost, count)) =
                estimator.bounded_score(&model, samples, threshold, bound, &mut residuals)
            else {
                continue;
            };
            let mut candidate = Scored { model, cost, count };
            if count > E::MIN_SAMPLES {
                optimize_locally(
                    estimator,
                    samples,
                    threshold,
                    &mut candidate,
                    &mut residuals,
                );
            }
            dynamic_max = trials_for(candidate.count as f64 / n as f64);
            best = Some(candidate);
        }
        if (trials >= dynamic_max && trials >= options.min_trials) || n == E::MIN_SAMPLES {
            break;
        }
    }
    let best = best?;
    estimator.residuals(&best.model, samples, &mut residuals);
    let inliers: Vec<bool> = residuals.iter().map(|&r| r <= threshold).collect();
    let num_inliers = inliers.iter().filter(|&&b| b).count();
    (num_inliers >= E::MIN_SAMPLES).then_some(RansacReport {
        model: best.model,
        inliers,
        num_inliers,
        trials,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// A 2D line y = a x + b through two points, refit by least squares.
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
        fn refine(&self, _: &(f64, f64), inliers: &[&(f64, f64)]) -> Option<(f64, f64)> {
            let n = inliers.len() as f64;
            let (sx, sy) = inliers
                .iter()
                .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
            let (mx, my) = (sx / n, sy / n);
            let sxx: f64 = inliers.iter().map(|p| (p.0 - mx).powi(2)).sum();
            let sxy: f64 = inliers.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            (sxx > 0.0).then(|| (sxy / sxx, my - sxy / sxx * mx))
        }
    }

    #[test]
    fn finds_the_line_and_stops_by_colmaps_rule() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let samples: Vec<(f64, f64)> = (0..500)
            .map(|i| {
                let x = i as f64 * 0.1;
                if i % 10 < 3 {
                    (x, rng.gen_range(-50.0..50.0))
                } else {
                    (x, 2.0 * x - 1.0 + rng.gen_range(-0.05..0.05))
                }
            })
            .collect();
        let options = LoMsacOptions {
            max_error: 0.1,
            ..Default::default()
        };
        let report = lo_msac(&LineEstimator, &samples, &options).unwrap();
        assert!((report.model.0 - 2.0).abs() < 1e-3 && (report.model.1 + 1.0).abs() < 0.02);
        assert!(report.num_inliers >= 345, "{} inliers", report.num_inliers);
        // 70% inliers and samples of 2 need 3·⌈ln(0.001)/ln(0.51)⌉ ≈ 31 trials: the minimum rules.
        assert_eq!(report.trials, options.min_trials);
        let again = lo_msac(&LineEstimator, &samples, &options).unwrap();
        assert_eq!(report.inliers, again.inliers, "same seed, same result");
    }

    #[test]
    fn trial_counts_are_colmaps() {
        // ln(0.001)/ln(1 − 0.25⁴) · 3 = 5294.8…: COLMAP's cap for homographies at 25% inliers.
        assert_eq!(num_trials(0.25, 4, 0.999, 3.0), 5295);
        assert_eq!(num_trials(1.0, 7, 0.999, 3.0), 1);
        assert_eq!(num_trials(0.0, 7, 0.999, 3.0), usize::MAX);
        assert!(lo_msac(&LineEstimator, &[(0.0, 1.0)], &LoMsacOptions::default()).is_none());
    }
}
