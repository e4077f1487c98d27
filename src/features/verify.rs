//! Geometric verification of putative matches: the step that turns an image pair's raw feature
//! matches into its row of COLMAP's `two_view_geometries` table, which both COLMAP's mapper and
//! ours read (SPEC §1).
//!
//! It follows COLMAP 3.8's `TwoViewGeometry::Estimate` (src/estimators/two_view_geometry.cc):
//! a fundamental matrix (seven-point samples) and a homography (four-point samples, DLT refits)
//! on pixel coordinates, and, when both cameras have a focal prior, an essential matrix
//! (five-point samples on undistorted normalized coordinates, at the pixel threshold divided by
//! the mean focal), each by LO-MSAC ([`crate::geometry::lo_msac`]: COLMAP's LO-RANSAC with its
//! trial counts, scored by MSAC instead of the inlier count). Where we differ on purpose: F's
//! local refits are reweighted eight-point fits (robust to the outliers inside the 4 px band,
//! see [`crate::geometry::fundamental::refine_fundamental`]), E's are linear eight-point fits
//! projected to essential matrices and the final E is polished by glomesh's Sampson
//! Levenberg–Marquardt refinement, and homography samples whose points H would fold are
//! refused before scoring. Their inlier counts decide the configuration:
//!
//! - calibrated (`EstimateCalibrated`): CALIBRATED when E has more than `min_E_F_inlier_ratio`
//!   of F's inliers (and at least `min_num_inliers`); the inliers are E's or F's, whichever are
//!   more. PLANAR_OR_PANORAMIC instead when H has more than `max_H_inlier_ratio` of E's inliers
//!   (H's inliers then if more). If E fails that test the pair is judged as uncalibrated below;
//!   if F fails too, an H with enough inliers makes it PLANAR_OR_PANORAMIC.
//! - uncalibrated (`EstimateUncalibrated`): UNCALIBRATED with F's inliers, or
//!   PLANAR_OR_PANORAMIC when H has more than `max_H_inlier_ratio` of F's inliers (H's inliers
//!   then if at least as many).
//! - DEGENERATE when there are fewer than `min_num_inliers` matches or no model reaches that
//!   many inliers (with zero matrices; COLMAP keeps what its estimators found).
//!
//! With [`VerifyOptions::compute_relative_pose`], a calibrated pair also gets its relative pose
//! (COLMAP's `EstimateRelativePose`): from E by cheirality, or, for PLANAR_OR_PANORAMIC, from
//! the decomposition of H, which splits it into PLANAR (t ≠ 0) and PANORAMIC (t = 0).
//!
//! Not done (COLMAP options that are off, or that we turn off): watermark detection (COLMAP's
//! `detect_watermark` is on by default; WATERMARK pairs are usable for our mapper either way,
//! see `sfm::view_graph::USABLE_CONFIGS`), multiple models (`multiple_models`, off), and
//! `force_H_use` (off). Matrices not estimated are stored as zeros, as COLMAP writes them.

use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::geometry::essential::{pose_from_essential, Correspondence, EssentialEstimator};
use crate::geometry::fundamental::{FundamentalEstimator, LinearRefitEssentialEstimator};
use crate::geometry::homography::{pose_from_homography, HomographyEstimator};
use crate::geometry::lo_msac::{lo_msac, LoMsacOptions};
use crate::geometry::pose::qvec;
use crate::geometry::ransac::{msac_score, Estimator, RansacReport};
use crate::ids::ImageId;
use crate::io::colmap_db::{DbCamera, TwoViewConfig, TwoViewGeometry};

/// Options of [`verify_pair`]. Defaults are COLMAP 3.8's feature matcher's
/// (`SiftMatchingOptions`, copied into `TwoViewGeometry::Options` by its verifier) unless
/// marked *chosen*.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerifyOptions {
    /// Inlier threshold in pixels: Sampson error (F), transfer error (H); for E divided by the
    /// mean focal of each camera and averaged (`ImageToWorldThreshold`). COLMAP: 4.
    pub max_error: f64,
    /// RANSAC confidence. COLMAP: 0.999.
    pub confidence: f64,
    /// Bounds on the trials per model. COLMAP: 100 and 10000.
    pub min_num_trials: usize,
    pub max_num_trials: usize,
    /// Trials are capped at what this inlier ratio needs (with COLMAP's multiplier 3: 5295 for
    /// H; F and E reach `max_num_trials`). COLMAP: 0.25.
    pub min_inlier_ratio: f64,
    /// Fewer inliers than this and the pair is DEGENERATE. COLMAP: 15.
    pub min_num_inliers: usize,
    /// E's inliers over F's above which the calibration is trusted. COLMAP: 0.95.
    pub min_e_f_inlier_ratio: f64,
    /// H's inliers over E's (F's) above which the pair is planar or panoramic. COLMAP: 0.8.
    pub max_h_inlier_ratio: f64,
    /// Relative pose (qvec, tvec) of calibrated pairs: CALIBRATED ones from E, planar ones from
    /// H (then PLANAR or PANORAMIC). COLMAP's matcher: false (zero qvec/tvec, and
    /// PLANAR_OR_PANORAMIC for every planar pair). *Chosen*: true; it costs one cheirality pass
    /// over the inliers. Pairs without both focal priors, and calibrated ones judged
    /// UNCALIBRATED, never get one (theirs stay zero); COLMAP decomposes its E for them anyway,
    /// which for a pair without priors is the zero matrix.
    pub compute_relative_pose: bool,
    /// Seed of the samplers (each model its own stream): the same seed, the same geometry.
    pub seed: u64,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            max_error: 4.0,
            confidence: 0.999,
            min_num_trials: 100,
            max_num_trials: 10_000,
            min_inlier_ratio: 0.25,
            min_num_inliers: 15,
            min_e_f_inlier_ratio: 0.95,
            max_h_inlier_ratio: 0.8,
            compute_relative_pose: true,
            seed: 0,
        }
    }
}

impl VerifyOptions {
    /// The LO-MSAC options of one model at threshold `max_error` (its unit) and seed offset.
    fn msac(&self, max_error: f64, stream: u64) -> LoMsacOptions {
        LoMsacOptions {
            max_error,
            confidence: self.confidence,
            min_trials: self.min_num_trials,
            max_trials: self.max_num_trials,
            min_inlier_ratio: self.min_inlier_ratio,
            seed: self.seed.wrapping_add(stream),
            ..LoMsacOptions::default()
        }
    }
}

/// The three models, as the decision names the one whose inliers a pair keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    Essential,
    Fundamental,
    Homography,
}

/// Inlier counts of the three models; `None` where the estimation failed or did not run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ModelInliers {
    pub essential: Option<usize>,
    pub fundamental: Option<usize>,
    pub homography: Option<usize>,
}

/// What [`verify_pair_report`] found: the geometry and how it was decided.
#[derive(Clone, Debug, PartialEq)]
pub struct Verification {
    pub geometry: TwoViewGeometry,
    /// Whether E was estimated (both cameras have a valid focal prior).
    pub calibrated: bool,
    pub inliers: ModelInliers,
    /// Matches dropped before estimation: an index out of range or a non-finite point.
    pub dropped_matches: usize,
}

/// The verified two-view geometry of images `image_id1`, `image_id2` from their `matches`
/// (rows of (index into `points1`, index into `points2`)); points are pixels, the top-left pixel
/// centre at (0.5, 0.5). Never panics: invalid matches are dropped, and a pair without a model
/// is DEGENERATE with no inliers. F, E, H are oriented `x2ᵀ F x1 = 0`, `x2 ~ H x1` (image 2's
/// point left), qvec/tvec are image 2 from image 1. To store it as COLMAP's matcher would,
/// pass it through [`matcher_row`].
#[allow(clippy::too_many_arguments)]
pub fn verify_pair(
    camera1: &DbCamera,
    camera2: &DbCamera,
    points1: &[[f64; 2]],
    points2: &[[f64; 2]],
    matches: &[[u32; 2]],
    image_id1: ImageId,
    image_id2: ImageId,
    options: &VerifyOptions,
) -> TwoViewGeometry {
    let pair = Pair {
        camera1,
        camera2,
        points1,
        points2,
        image_id1,
        image_id2,
    };
    verify_pair_report(&pair, matches, options).geometry
}

/// The inputs of one pair but its matches.
#[derive(Clone, Copy, Debug)]
pub struct Pair<'a> {
    pub camera1: &'a DbCamera,
    pub camera2: &'a DbCamera,
    pub points1: &'a [[f64; 2]],
    pub points2: &'a [[f64; 2]],
    pub image_id1: ImageId,
    pub image_id2: ImageId,
}

/// [`verify_pair`] with the inlier counts of every model.
pub fn verify_pair_report(
    pair: &Pair<'_>,
    matches: &[[u32; 2]],
    options: &VerifyOptions,
) -> Verification {
    let (kept, pixels) = valid_matches(pair.points1, pair.points2, matches);
    let dropped_matches = matches.len() - kept.len();
    let calibrated = has_focal_prior(pair.camera1) && has_focal_prior(pair.camera2);
    let mut verification = Verification {
        geometry: empty_geometry(pair.image_id1, pair.image_id2, TwoViewConfig::Degenerate),
        calibrated,
        inliers: ModelInliers::default(),
        dropped_matches,
    };
    if kept.len() < options.min_num_inliers {
        return verification;
    }
    let fits = fit_models(pair, &pixels, calibrated, options);
    verification.inliers = fits.inliers();
    let decision = if calibrated {
        decide_calibrated(&verification.inliers, options)
    } else {
        decide_uncalibrated(&verification.inliers, options)
    };
    let Some((config, chosen)) = decision else {
        return verification;
    };
    let mask = fits.mask(chosen);
    let geometry = &mut verification.geometry;
    geometry.config = config;
    geometry.inlier_matches = kept
        .iter()
        .zip(mask)
        .filter(|(_, &inlier)| inlier)
        .map(|(m, _)| *m)
        .collect();
    geometry.f = Some(fits.matrix(Model::Fundamental));
    geometry.e = Some(fits.matrix(Model::Essential));
    geometry.h = Some(fits.matrix(Model::Homography));
    if calibrated && options.compute_relative_pose {
        let inliers: Vec<&Correspondence> = fits
            .normalized
            .iter()
            .zip(mask)
            .filter(|(_, &inlier)| inlier)
            .map(|(c, _)| c)
            .collect();
        relative_pose(geometry, &fits, pair, &inliers);
    }
    verification
}

/// COLMAP's matcher writes a pair with fewer than `min_num_inliers` inlier matches as a
/// default `TwoViewGeometry`: UNDEFINED, no inliers, zero matrices (`FeatureMatcherController`
/// in 3.8's feature/matching.cc). DEGENERATE rows are thus not in its databases.
pub fn matcher_row(geometry: TwoViewGeometry, options: &VerifyOptions) -> TwoViewGeometry {
    if geometry.inlier_matches.len() < options.min_num_inliers {
        empty_geometry(
            geometry.image_id1,
            geometry.image_id2,
            TwoViewConfig::Undefined,
        )
    } else {
        geometry
    }
}

/// A geometry without a model: `config`, no inliers, F, E, H, qvec, tvec all zero (COLMAP's
/// default-constructed `TwoViewGeometry`).
fn empty_geometry(
    image_id1: ImageId,
    image_id2: ImageId,
    config: TwoViewConfig,
) -> TwoViewGeometry {
    TwoViewGeometry {
        image_id1,
        image_id2,
        config,
        inlier_matches: Vec::new(),
        f: Some(Matrix3::zeros()),
        e: Some(Matrix3::zeros()),
        h: Some(Matrix3::zeros()),
        qvec: Some([0.0; 4]),
        tvec: Some(Vector3::zeros()),
    }
}

/// The matches whose indices are in range and whose points are finite, with their pixel
/// correspondences.
fn valid_matches(
    points1: &[[f64; 2]],
    points2: &[[f64; 2]],
    matches: &[[u32; 2]],
) -> (Vec<[u32; 2]>, Vec<Correspondence>) {
    let point = |points: &[[f64; 2]], i: u32| {
        let p = points.get(usize::try_from(i).ok()?)?;
        p.iter()
            .all(|v| v.is_finite())
            .then(|| Vector2::new(p[0], p[1]))
    };
    matches
        .iter()
        .filter_map(|m| {
            let c = Correspondence {
                x1: point(points1, m[0])?,
                x2: point(points2, m[1])?,
            };
            Some((*m, c))
        })
        .unzip()
}

/// A focal prior that can be used: the flag, and intrinsics that pass [`Camera::check`] with
/// the model's parameter count (a camera with a zero or NaN focal is verified as uncalibrated
/// rather than divided by; the cameras are read only here).
fn has_focal_prior(camera: &DbCamera) -> bool {
    let c = &camera.camera;
    camera.prior_focal_length && c.params.len() == c.model.num_params() && c.check().is_ok()
}

/// COLMAP's `CalibrationMatrix` (distortion left out).
fn calibration_matrix(camera: &Camera) -> Matrix3<f64> {
    let (fx, fy) = camera.focal();
    let (cx, cy) = camera.principal_point();
    Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0)
}

/// The three models' LO-MSAC outcomes and the normalized correspondences E was fit to.
struct Fits {
    essential: Option<RansacReport<Matrix3<f64>>>,
    fundamental: Option<RansacReport<Matrix3<f64>>>,
    homography: Option<RansacReport<Matrix3<f64>>>,
    /// Undistorted normalized coordinates (empty when uncalibrated).
    normalized: Vec<Correspondence>,
}

impl Fits {
    fn report(&self, model: Model) -> Option<&RansacReport<Matrix3<f64>>> {
        match model {
            Model::Essential => self.essential.as_ref(),
            Model::Fundamental => self.fundamental.as_ref(),
            Model::Homography => self.homography.as_ref(),
        }
    }

    fn inliers(&self) -> ModelInliers {
        let count = |model| self.report(model).map(|r| r.num_inliers);
        ModelInliers {
            essential: count(Model::Essential),
            fundamental: count(Model::Fundamental),
            homography: count(Model::Homography),
        }
    }

    /// The model's inlier mask; empty when it failed (COLMAP's empty `inlier_mask`).
    fn mask(&self, model: Model) -> &[bool] {
        self.report(model).map_or(&[], |r| &r.inliers)
    }

    /// The model's matrix at unit Frobenius norm, zero when it failed or did not run.
    fn matrix(&self, model: Model) -> Matrix3<f64> {
        self.report(model)
            .map(|r| r.model / r.model.norm())
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .unwrap_or_else(Matrix3::zeros)
    }
}

/// F and H on pixels and, for a calibrated pair, E on normalized coordinates.
fn fit_models(
    pair: &Pair<'_>,
    pixels: &[Correspondence],
    calibrated: bool,
    options: &VerifyOptions,
) -> Fits {
    let fundamental = lo_msac(
        &FundamentalEstimator,
        pixels,
        &options.msac(options.max_error, 0),
    );
    let homography = lo_msac(
        &HomographyEstimator,
        pixels,
        &options.msac(options.max_error, 1),
    );
    let (cam1, cam2) = (&pair.camera1.camera, &pair.camera2.camera);
    let normalized: Vec<Correspondence> = if calibrated {
        pixels
            .iter()
            .map(|c| Correspondence {
                x1: cam1.image_to_normalized(c.x1),
                x2: cam2.image_to_normalized(c.x2),
            })
            .collect()
    } else {
        Vec::new()
    };
    let essential = calibrated
        .then(|| {
            let threshold = 0.5
                * (options.max_error / cam1.mean_focal() + options.max_error / cam2.mean_focal());
            let report = lo_msac(
                &LinearRefitEssentialEstimator,
                &normalized,
                &options.msac(threshold, 2),
            )?;
            Some(polish(&EssentialEstimator, &normalized, threshold, report))
        })
        .flatten();
    Fits {
        essential,
        fundamental,
        homography,
        normalized,
    }
}

/// `report`'s model refit by `estimator` on its inliers, kept when its MSAC cost at `max_error`
/// is no higher (as [`crate::geometry::ransac::ransac`] ends), with the inliers recounted.
fn polish<E: Estimator>(
    estimator: &E,
    samples: &[E::Sample],
    max_error: f64,
    report: RansacReport<E::Model>,
) -> RansacReport<E::Model> {
    let threshold = max_error * max_error;
    let inliers: Vec<&E::Sample> = samples
        .iter()
        .zip(&report.inliers)
        .filter(|(_, &inlier)| inlier)
        .map(|(s, _)| s)
        .collect();
    let Some(refined) = estimator.refine(&report.model, &inliers) else {
        return report;
    };
    let mut residuals = vec![0.0; samples.len()];
    estimator.residuals(&report.model, samples, &mut residuals);
    let (cost, _) = msac_score(&residuals, threshold);
    estimator.residuals(&refined, samples, &mut residuals);
    let (refined_cost, num_inliers) = msac_score(&residuals, threshold);
    if refined_cost > cost || num_inliers < E::MIN_SAMPLES {
        return report;
    }
    RansacReport {
        model: refined,
        inliers: residuals.iter().map(|&r| r <= threshold).collect(),
        num_inliers,
        trials: report.trials,
    }
}

/// `a / b` as COLMAP's double division: infinite for a / 0, NaN for 0 / 0 (which fails every
/// comparison, as in C++).
fn ratio(a: Option<usize>, b: Option<usize>) -> f64 {
    a.unwrap_or(0) as f64 / b.unwrap_or(0) as f64
}

/// Whether `count` is a successful model with at least `min` inliers.
fn enough(count: Option<usize>, min: usize) -> bool {
    count.is_some_and(|n| n >= min)
}

/// COLMAP's `EstimateCalibrated` decision: the configuration and the model whose inliers the
/// pair keeps, `None` for DEGENERATE.
pub fn decide_calibrated(
    n: &ModelInliers,
    options: &VerifyOptions,
) -> Option<(TwoViewConfig, Model)> {
    let min = options.min_num_inliers;
    let (e, f, h) = (n.essential, n.fundamental, n.homography);
    if !(enough(e, min) || enough(f, min) || enough(h, min)) {
        return None;
    }
    if enough(e, min) && ratio(e, f) > options.min_e_f_inlier_ratio {
        let (count, model) = if e.unwrap_or(0) >= f.unwrap_or(0) {
            (e, Model::Essential)
        } else {
            (f, Model::Fundamental)
        };
        if ratio(h, e) <= options.max_h_inlier_ratio {
            return Some((TwoViewConfig::Calibrated, model));
        }
        let model = if h.unwrap_or(0) > count.unwrap_or(0) {
            Model::Homography
        } else {
            model
        };
        Some((TwoViewConfig::PlanarOrPanoramic, model))
    } else if enough(f, min) {
        let planar = ratio(h, f) > options.max_h_inlier_ratio;
        let model = if planar && h.unwrap_or(0) > f.unwrap_or(0) {
            Model::Homography
        } else {
            Model::Fundamental
        };
        let config = if planar {
            TwoViewConfig::PlanarOrPanoramic
        } else {
            TwoViewConfig::Uncalibrated
        };
        Some((config, model))
    } else if enough(h, min) {
        Some((TwoViewConfig::PlanarOrPanoramic, Model::Homography))
    } else {
        None
    }
}

/// COLMAP's `EstimateUncalibrated` decision: F's inliers, but H's for PLANAR_OR_PANORAMIC when
/// they are at least as many (`>=` here, `>` in the calibrated branches, as in COLMAP).
pub fn decide_uncalibrated(
    n: &ModelInliers,
    options: &VerifyOptions,
) -> Option<(TwoViewConfig, Model)> {
    let min = options.min_num_inliers;
    let (f, h) = (n.fundamental, n.homography);
    if !(enough(f, min) || enough(h, min)) {
        return None;
    }
    if ratio(h, f) <= options.max_h_inlier_ratio {
        return Some((TwoViewConfig::Uncalibrated, Model::Fundamental));
    }
    let model = if h.unwrap_or(0) >= f.unwrap_or(0) {
        Model::Homography
    } else {
        Model::Fundamental
    };
    Some((TwoViewConfig::PlanarOrPanoramic, model))
}

/// COLMAP's `EstimateRelativePose` for a calibrated pair: from E by cheirality (CALIBRATED), or
/// from H's decomposition, which makes PLANAR_OR_PANORAMIC into PANORAMIC when its translation
/// is zero and PLANAR otherwise (t then as the decomposition scales it, as COLMAP stores it).
fn relative_pose(
    geometry: &mut TwoViewGeometry,
    fits: &Fits,
    pair: &Pair<'_>,
    inliers: &[&Correspondence],
) {
    let pose = match geometry.config {
        TwoViewConfig::Calibrated => {
            Some(pose_from_essential(&fits.matrix(Model::Essential), inliers).0)
        }
        TwoViewConfig::PlanarOrPanoramic => {
            let k1 = calibration_matrix(&pair.camera1.camera);
            let k2 = calibration_matrix(&pair.camera2.camera);
            let pose = pose_from_homography(&fits.matrix(Model::Homography), &k1, &k2, inliers);
            if let Some((pose, _)) = &pose {
                geometry.config = if pose.translation.vector == Vector3::zeros() {
                    TwoViewConfig::Panoramic
                } else {
                    TwoViewConfig::Planar
                };
            }
            pose.map(|(pose, _)| pose)
        }
        _ => None,
    };
    if let Some(pose) = pose {
        geometry.qvec = Some(qvec(&pose));
        geometry.tvec = Some(pose.translation.vector);
    }
}

#[cfg(test)]
mod tests;
