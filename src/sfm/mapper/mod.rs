//! The global mapper (SPEC §2, GLOMAP's pipeline): view graph from the database → relative poses
//! → rotation averaging → tracks → global positioning → bundle adjustment with filtering and
//! retriangulation → a COLMAP sparse model.
//!
//! Stages keep their own modules; this one only orchestrates them and owns the reconstruction
//! state ([`Reconstruction`] in [`super::filtering`]) between bundle adjustments.

mod adjust;
mod error;
mod global;
mod model;
mod options;
mod stages;
mod stats;

pub use error::SfmError;
pub use options::SfmOptions;
pub use stats::{FocalRun, SfmStats, StageTime};

use std::collections::BTreeMap;

use adjust::Adjuster;
use global::{global_stages, GlobalSummary};
use model::to_model;
use stages::Stages;

use crate::bridge::solver::SolverError;
use crate::io::colmap_db::ColmapDatabase;
use crate::io::colmap_model::SparseModel;

use super::filtering::Reconstruction;
use super::focal_calibration::{
    calibrate_focals, CalibrationPair, FocalCalibration, FocalCalibrationOptions,
};
use super::incremental::{seed_reconstruction, IncrementalOptions};
use super::registration::{register_remaining_images, RegistrationStats, Schedule};
use super::relative_pose::{estimate_relative_poses, PairRejection, RelativePose};
use super::sanity::check_model;
use super::view_graph::{bridges, load_view_graph, ViewGraphInput};

/// The incremental fallback refines intrinsics only once this many images are registered.
const INTRINSICS_FROM_IMAGES: usize = 5;

/// Whether to draw a spinner per stage on stderr (hidden anyway when stderr is not a terminal).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    Hidden,
    Stderr,
}

/// The model (registered images only, grey points; see [`super::output::colour_points`]) and its
/// statistics.
#[derive(Clone, Debug)]
pub struct SfmResult {
    pub model: SparseModel,
    pub stats: SfmStats,
}

fn rejection_name(r: PairRejection) -> &'static str {
    match r {
        PairRejection::NoModel => "relative pose: no model",
        PairRejection::TooFewInliers => "relative pose: too few inliers",
        PairRejection::LowInlierRatio => "relative pose: low inlier ratio",
        PairRejection::BadKeypointIndex => "relative pose: bad keypoint index",
    }
}

/// Calibrates the focal lengths of `input`'s cameras without a prior from the fundamental
/// matrices of its unambiguous pairs, in place.
fn calibrate_view_graph(
    input: &mut ViewGraphInput,
    options: &FocalCalibrationOptions,
) -> FocalCalibration {
    let free: Vec<bool> = input.prior_focal_length.iter().map(|&p| !p).collect();
    let pairs: Vec<CalibrationPair> = input
        .pairs
        .iter()
        .filter(|p| !p.ambiguous && p.matches.len() >= options.min_matches)
        .filter_map(|p| {
            Some(CalibrationPair {
                camera_i: input.image_camera[p.i],
                camera_j: input.image_camera[p.j],
                fundamental: p.fundamental?,
            })
        })
        .collect();
    calibrate_focals(&mut input.cameras, &free, &pairs, options)
}

/// Runs the whole global mapper on `database`. Cameras without a focal prior are mapped again
/// from the focal that bundle adjustment found, while it moved by more than
/// [`SfmOptions::focal_rerun_min_change`] (see there); the run that registers the most images
/// is kept.
pub fn run_global_sfm(
    database: &ColmapDatabase,
    options: &SfmOptions,
    progress: Progress,
) -> Result<SfmResult, SfmError> {
    let db_name = database.path().display().to_string();
    let mut stages = Stages::new(progress);

    stages.start("load");
    let mut input = load_view_graph(database)?;
    let mut best = map_view_graph(input.clone(), &db_name, options, &mut stages)?;
    let mut runs = vec![focal_run(&input, &best)];
    for _ in 0..options.focal_reruns {
        let change = runs.last().map_or(0.0, |r| r.max_relative_change());
        if change <= options.focal_rerun_min_change {
            break;
        }
        // Start from the adjusted focal, and do not let the pairs' F move it again: bundle
        // adjustment over the whole model knows it better than any pair.
        for (camera, &prior) in input.cameras.iter_mut().zip(&input.prior_focal_length) {
            if let Some(adjusted) = best.model.cameras.get(&camera.id).filter(|_| !prior) {
                let scale = adjusted.mean_focal() / camera.mean_focal();
                for f in camera
                    .params
                    .iter_mut()
                    .take(camera.model.num_focal_params())
                {
                    *f *= scale;
                }
            }
        }
        // A run that needed the incremental model needs it again: the global stages would
        // only repeat what was not kept.
        let rerun_options = SfmOptions {
            focal_calibration: FocalCalibrationOptions {
                enabled: false,
                ..options.focal_calibration.clone()
            },
            incremental: IncrementalOptions {
                always: options.incremental.always || best.stats.incremental,
                ..options.incremental.clone()
            },
            ..options.clone()
        };
        let Ok(result) = map_view_graph(input.clone(), &db_name, &rerun_options, &mut stages)
        else {
            break;
        };
        runs.push(focal_run(&input, &result));
        let key = |r: &SfmResult| (r.stats.registered_images, r.stats.points);
        if key(&result) < key(&best) {
            break;
        }
        best = result;
    }
    stages.finish_stage();
    best.stats.focal_runs = runs;
    best.stats.stage_seconds = std::mem::take(&mut stages.times);
    best.stats.wall_seconds = stages.started.elapsed().as_secs_f64();
    Ok(best)
}

/// The start and adjusted focal of every camera without a prior in one mapping run.
fn focal_run(input: &ViewGraphInput, result: &SfmResult) -> FocalRun {
    let cameras = input
        .cameras
        .iter()
        .zip(&input.prior_focal_length)
        .filter(|(_, &prior)| !prior)
        .filter_map(|(camera, _)| {
            let adjusted = result.model.cameras.get(&camera.id)?;
            Some((camera.id.0, camera.mean_focal(), adjusted.mean_focal()))
        })
        .collect();
    FocalRun {
        cameras,
        registered_images: result.stats.registered_images,
        points: result.stats.points,
    }
}

/// One mapping run of `input` (already loaded), from its cameras' focals.
fn map_view_graph(
    mut input: ViewGraphInput,
    db_name: &str,
    options: &SfmOptions,
    stages: &mut Stages,
) -> Result<SfmResult, SfmError> {
    let db_name = db_name.to_string();
    let mut warnings = input.warnings.clone();
    let mut rejected_pairs: BTreeMap<String, usize> = input.skipped_pairs.clone();

    let mut calibrated_cameras = 0;
    if options.focal_calibration.enabled {
        stages.start("focal calibration");
        let calibration = calibrate_view_graph(&mut input, &options.focal_calibration);
        calibrated_cameras = calibration.calibrated.len();
        if !calibration.rejected.is_empty() {
            warnings.push(format!(
                "focal calibration: {} cameras left their focal bounds and keep their start",
                calibration.rejected.len()
            ));
        }
    }

    stages.start("relative poses");
    let cameras: Vec<_> = input
        .image_camera
        .iter()
        .map(|&c| &input.cameras[c])
        .collect();
    let estimates = estimate_relative_poses(
        &cameras,
        &input.keypoints,
        &input.pairs,
        &options.relative_pose,
    );
    let mut relative_poses = Vec::new();
    for estimate in estimates {
        match estimate {
            Ok(pose) => relative_poses.push(pose),
            Err(reason) => {
                *rejected_pairs
                    .entry(rejection_name(reason).into())
                    .or_default() += 1
            }
        }
    }
    if relative_poses.is_empty() {
        let reasons = if rejected_pairs.is_empty() {
            "the database has no matched image pairs".to_string()
        } else {
            rejected_pairs
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(SfmError::EmptyViewGraph {
            database: db_name,
            loaded: input.pairs.len(),
            reasons,
        });
    }

    if options.drop_ambiguous_bridges {
        // One pass suffices: no cycle passes through a bridge, so removing bridges changes no
        // other edge's membership of a cycle.
        let pairs: Vec<(usize, usize)> = relative_poses.iter().map(|p| (p.i, p.j)).collect();
        let is_bridge = bridges(input.images.len(), &pairs);
        let before = relative_poses.len();
        let mut index = 0;
        relative_poses.retain(|p| {
            let keep = !(is_bridge[index] && p.ambiguous);
            index += 1;
            keep
        });
        let dropped = before - relative_poses.len();
        if dropped > 0 {
            *rejected_pairs
                .entry("view graph: planar or panoramic pair on no cycle".into())
                .or_default() += dropped;
        }
    }

    let with_matches: Vec<bool> = {
        let mut seen = vec![false; input.images.len()];
        for p in &input.pairs {
            seen[p.i] = true;
            seen[p.j] = true;
        }
        seen
    };
    let matched = with_matches.iter().filter(|&&m| m).count();
    let ba_error = |source| SfmError::Solver {
        database: db_name.clone(),
        stage: "bundle adjustment",
        source,
    };
    // `--mapper incremental` skips the global stages altogether.
    let global = if options.incremental.enabled && options.incremental.always {
        None
    } else {
        Some(global_stages(
            &input,
            &cameras,
            &relative_poses,
            options,
            stages,
            &db_name,
            &mut rejected_pairs,
        )?)
    };
    let too_small = global.as_ref().is_none_or(|g| {
        (g.summary.rotation_averaging_images as f64)
            < options.incremental.min_global_fraction * matched as f64
            || !g.summary.positioning_converged
    });
    let mut incremental = false;
    let (mut reconstruction, mut adjuster, mut registration, summary) = match global {
        Some(g) => (
            Some(g.reconstruction),
            Some(g.adjuster),
            g.registration,
            g.summary,
        ),
        None => (
            None,
            None,
            RegistrationStats::default(),
            GlobalSummary::default(),
        ),
    };
    if options.incremental.enabled && (options.incremental.always || too_small) {
        stages.start("incremental");
        if let Some((seed, seed_adjuster, seed_registration)) =
            grow_incremental(&input, &relative_poses, options, matched).map_err(ba_error)?
        {
            let count = |r: &Reconstruction| r.registered.iter().filter(|&&x| x).count();
            if options.incremental.always
                || reconstruction
                    .as_ref()
                    .is_none_or(|r| count(&seed) >= count(r))
            {
                reconstruction = Some(seed);
                registration = seed_registration;
                adjuster = Some(seed_adjuster);
                incremental = true;
            }
        }
    }
    let (Some(mut reconstruction), Some(mut adjuster)) = (reconstruction, adjuster) else {
        return Err(SfmError::Degenerate {
            database: db_name,
            stage: "incremental",
            what: "no image pair triangulates to seed a model".into(),
        });
    };
    let mut retriangulated = 0;
    if options.retriangulate {
        stages.start("retriangulation");
        retriangulated = reconstruction.retriangulate(options);
        stages.start("bundle adjustment (final)");
        adjuster
            .solve(&mut reconstruction, false, true)
            .map_err(ba_error)?;
        adjuster.filters.push(reconstruction.filter(options));
    }
    reconstruction.drop_weak_images(options.min_observations_per_image);

    stages.start("model");
    reconstruction.normalize(&options.sanity);
    let model = to_model(&input, &reconstruction);
    if model.points.is_empty() || model.images.len() < 2 {
        return Err(SfmError::Degenerate {
            database: db_name,
            stage: "bundle adjustment",
            what: format!(
                "{} images and {} points survive filtering (too little parallax: a pure \
                 rotation, or a too-short baseline)",
                model.images.len(),
                model.points.len()
            ),
        });
    }
    let health = check_model(&model, &options.sanity).map_err(|what| SfmError::Degenerate {
        database: db_name.clone(),
        stage: "model check",
        what: format!("{what}; no model written"),
    })?;
    let left_out = input
        .images
        .iter()
        .enumerate()
        .filter(|(i, image)| with_matches[*i] && !model.images.contains_key(&image.id))
        .count();
    if left_out > 0 {
        warnings.push(format!(
            "{left_out} matched images are not registered (outside the view graph's largest \
             component, or no absolute pose against the model's points)"
        ));
    }
    let observations_total = model.num_observations();
    // COLMAP's `ComputeMeanReprojectionError`: the mean over points of each point's error.
    let mean_error =
        model.points.values().map(|p| p.error).sum::<f64>() / model.points.len().max(1) as f64;
    let stats = SfmStats {
        database: db_name,
        input_images: input.images.len(),
        registered_images: model.images.len(),
        points: model.points.len(),
        observations: observations_total,
        mean_track_length: model.mean_track_length(),
        mean_reprojection_error_px: mean_error,
        pair_source: input.pair_source,
        input_pairs: input.pairs.len(),
        view_graph_pairs: summary.view_graph_pairs,
        rotation_residual_median_deg: summary.rotation_residual_median_deg,
        rejected_pairs,
        tracks: summary.tracks,
        positioning_observations: summary.positioning_observations,
        positioning_dropped_observations: summary.positioning_dropped_observations,
        bundle_adjustment_filters: std::mem::take(&mut adjuster.filters),
        small_angle_points_before_bundle_adjustment: summary
            .small_angle_points_before_bundle_adjustment,
        positioning_iterations: summary.positioning_iterations,
        positioning_linear_start: summary.positioning_linear_start,
        bundle_adjustment_iterations: std::mem::take(&mut adjuster.iterations),
        retriangulated_points: retriangulated,
        calibrated_cameras,
        registration,
        incremental,
        bundle_adjustment_camera_spreads: std::mem::take(&mut reconstruction.camera_spreads),
        health,
        focal_runs: Vec::new(),
        stage_seconds: Vec::new(),
        wall_seconds: 0.0,
        warnings,
    };
    Ok(SfmResult { model, stats })
}

/// The incremental model ([`crate::sfm::incremental`]): the seed pair triangulated and adjusted,
/// then every image that absolute pose can add, with a bundle adjustment per 10% growth. `None`
/// without a seed pair.
fn grow_incremental<'a>(
    input: &ViewGraphInput,
    relative_poses: &[RelativePose],
    options: &'a SfmOptions,
    matched: usize,
) -> Result<Option<(Reconstruction, Adjuster<'a>, RegistrationStats)>, SolverError> {
    let Some(mut seed) = seed_reconstruction(input, relative_poses, &options.incremental) else {
        return Ok(None);
    };
    seed.retriangulate(options);
    let mut adjuster = Adjuster::new(options, matched, INTRINSICS_FROM_IMAGES);
    adjuster.adjust_and_filter(&mut seed)?;
    let schedule = Schedule {
        max_passes: 4 * matched,
        growth: Some(options.incremental.growth_per_bundle_adjustment),
    };
    let registration = register_remaining_images(&mut seed, input, options, schedule, |r| {
        adjuster.adjust_and_filter(r)
    })?;
    Ok(Some((seed, adjuster, registration)))
}
