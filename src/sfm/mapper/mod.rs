//! The global mapper (SPEC §2, GLOMAP's pipeline): view graph from the database → relative poses
//! → rotation averaging → tracks → global positioning → bundle adjustment with filtering and
//! retriangulation → a COLMAP sparse model.
//!
//! Stages keep their own modules; this one only orchestrates them and owns the reconstruction
//! state ([`Reconstruction`] in [`super::filtering`]) between bundle adjustments.

mod adjust;
mod error;
mod model;
mod options;
mod stages;
mod stats;

pub use error::SfmError;
pub use options::SfmOptions;
pub use stats::{FocalRun, SfmStats, StageTime};

use std::collections::BTreeMap;

use adjust::Adjuster;
use model::to_model;
use stages::Stages;

use nalgebra::Point3;

use crate::bridge::global_positioning::{
    global_positioning, linear_positions, random_positions, BearingObservation,
};
use crate::bridge::solver::LinearSolver;
use crate::geometry::pose_from_rotation_centre;
use crate::io::colmap_db::ColmapDatabase;
use crate::io::colmap_model::SparseModel;

use super::filtering::{Reconstruction, TrackPoint};
use super::focal_calibration::{
    calibrate_focals, CalibrationPair, FocalCalibration, FocalCalibrationOptions,
};
use super::incremental::seed_reconstruction;
use super::registration::{register_remaining_images, Schedule};
use super::relative_pose::{estimate_relative_poses, PairRejection};
use super::rotation_averaging::{average_rotations, RelativeRotation};
use super::sanity::check_model;
use super::tracks::build_tracks;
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
        let rerun_options = SfmOptions {
            focal_calibration: FocalCalibrationOptions {
                enabled: false,
                ..options.focal_calibration.clone()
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

    stages.start("rotation averaging");
    let edges: Vec<RelativeRotation> = relative_poses
        .iter()
        .map(|p| RelativeRotation {
            i: p.i,
            j: p.j,
            cam_j_from_cam_i: p.cam_j_from_cam_i.rotation,
            weight: p.inlier_matches.len() as f64,
        })
        .collect();
    let rotations = average_rotations(input.images.len(), &edges, &options.rotation_averaging)
        .map_err(|source| SfmError::RotationAveraging {
            database: db_name.clone(),
            source,
        })?;
    for (kept, error) in rotations.edge_kept.iter().zip(&rotations.edge_error_deg) {
        if !kept {
            let reason = if error.is_finite() {
                "rotation averaging: residual above threshold"
            } else {
                "rotation averaging: outside the largest component"
            };
            *rejected_pairs.entry(reason.into()).or_default() += 1;
        }
    }
    let view_graph_pairs = rotations.edge_kept.iter().filter(|&&k| k).count();
    let mut kept_residuals: Vec<f64> = rotations
        .edge_error_deg
        .iter()
        .zip(&rotations.edge_kept)
        .filter(|(e, &k)| k && e.is_finite())
        .map(|(e, _)| *e)
        .collect();
    kept_residuals.sort_by(f64::total_cmp);
    let rotation_residual_median_deg = kept_residuals
        .get(kept_residuals.len() / 2)
        .copied()
        .unwrap_or(0.0);
    let with_matches: Vec<bool> = {
        let mut seen = vec![false; input.images.len()];
        for p in &input.pairs {
            seen[p.i] = true;
            seen[p.j] = true;
        }
        seen
    };
    stages.start("tracks");
    // Registered images get compact indices; tracks are built in those.
    let registered: Vec<usize> = (0..input.images.len())
        .filter(|&i| rotations.cams_from_world[i].is_some())
        .collect();
    let mut compact = vec![usize::MAX; input.images.len()];
    for (k, &i) in registered.iter().enumerate() {
        compact[i] = k;
    }
    let matches = relative_poses
        .iter()
        .zip(&rotations.edge_kept)
        .filter(|(_, &kept)| kept)
        .flat_map(|(p, _)| {
            let (a, b) = (compact[p.i], compact[p.j]);
            p.inlier_matches.iter().map(move |&(x, y)| ((a, x), (b, y)))
        });
    let keypoint = |(image, k): (usize, u32)| {
        registered
            .get(image)
            .and_then(|&i| input.keypoints[i].get(k as usize))
            .copied()
    };
    let (tracks, track_stats) = build_tracks(matches, keypoint, &options.tracks);
    if tracks.is_empty() {
        return Err(SfmError::NoTracks {
            database: db_name,
            min_views: options.tracks.min_views,
            stats: track_stats,
        });
    }

    stages.start("global positioning");
    let rotations_reg: Vec<_> = registered
        .iter()
        .filter_map(|&i| rotations.cams_from_world[i])
        .collect();
    let mut observations = Vec::new();
    for (t, track) in tracks.iter().enumerate() {
        for &(image, k) in track {
            let Some(pixel) = keypoint((image, k)) else {
                continue;
            };
            let camera = cameras[registered[image]];
            observations.push(BearingObservation {
                image,
                point: t,
                bearing_world: rotations_reg[image].inverse() * camera.unproject(pixel),
            });
        }
    }
    let mut positioning_options = options.positioning.clone();
    let linear_start = (options.positioning_linear_start
        && registered.len() <= options.positioning_linear_start_max_images)
        .then(|| linear_positions(registered.len(), tracks.len(), &observations, 0.9))
        .flatten();
    let linear_start_used = linear_start.is_some();
    let (mut centres, mut points) = match linear_start {
        Some(start) => {
            positioning_options.scales_from_start = true;
            if options.linear_start_eliminates_scales {
                positioning_options.eliminate_scales = true;
            }
            start
        }
        None => (
            random_positions(
                registered.len(),
                options.positioning_init_half_extent,
                options.seed,
            ),
            random_positions(
                tracks.len(),
                options.positioning_init_half_extent,
                options.seed.wrapping_add(1),
            ),
        ),
    };
    if registered.len() <= options.dense_schur_max_images {
        positioning_options.eliminated_linear_solver = LinearSolver::DenseSchur;
    }
    let positioning = global_positioning(
        &mut centres,
        &mut points,
        &observations,
        &positioning_options,
    )
    .map_err(|source| SfmError::Solver {
        database: db_name.clone(),
        stage: "global positioning",
        source,
    })?;
    if !positioning.summary.usable {
        return Err(SfmError::Degenerate {
            database: db_name,
            stage: "global positioning",
            what: format!("no usable solution ({})", positioning.summary.message),
        });
    }
    let max_angle = options.max_angular_error_deg.to_radians();
    let mut kept_observations: Vec<Vec<(usize, u32)>> = vec![Vec::new(); tracks.len()];
    let mut dropped = 0;
    for obs in &observations {
        let ray = points[obs.point] - centres[obs.image];
        let angle = if ray.norm() > 0.0 {
            ray.angle(&obs.bearing_world)
        } else {
            f64::INFINITY
        };
        if angle <= max_angle {
            let feature = tracks[obs.point].iter().find(|f| f.0 == obs.image).copied();
            if let Some(f) = feature {
                kept_observations[obs.point].push(f);
            }
        } else {
            dropped += 1;
        }
    }

    let cams_from_world = rotations_reg
        .iter()
        .zip(&centres)
        .map(|(r, c)| pose_from_rotation_centre(*r, &Point3::from(*c)))
        .collect();
    let track_points: Vec<Option<TrackPoint>> = points
        .iter()
        .zip(kept_observations)
        .map(|(xyz, observations)| {
            (observations.len() >= 2).then_some(TrackPoint {
                xyz: *xyz,
                observations,
            })
        })
        .collect();
    let mut reconstruction = Reconstruction {
        images: registered.clone(),
        registered: vec![true; registered.len()],
        cams_from_world,
        cameras: input.cameras.clone(),
        image_camera: registered.iter().map(|&i| input.image_camera[i]).collect(),
        keypoints: registered
            .iter()
            .map(|&i| input.keypoints[i].clone())
            .collect(),
        tracks,
        points: track_points,
        camera_spreads: Vec::new(),
    };
    // Positioning fixes no scale (its first scale only); COLMAP normalizes here and keeps its
    // numbers in that range from then on.
    reconstruction.normalize(&options.sanity);

    stages.start("bundle adjustment");
    let mut small_angle_points_before_bundle_adjustment = 0;
    if options.drop_small_angle_points_before_bundle_adjustment {
        small_angle_points_before_bundle_adjustment =
            reconstruction.drop_small_angle_points(options.min_triangulation_angle_deg);
    }
    let ba_error = |source| SfmError::Solver {
        database: db_name.clone(),
        stage: "bundle adjustment",
        source,
    };
    let mut adjuster = Adjuster::new(options, registered.len(), 0);
    adjuster.rounds(&mut reconstruction).map_err(ba_error)?;

    stages.start("registration");
    let matched = with_matches.iter().filter(|&&m| m).count();
    let global_schedule = Schedule {
        max_passes: options.registration.max_passes,
        growth: None,
    };
    let mut registration =
        register_remaining_images(&mut reconstruction, &input, options, global_schedule, |r| {
            adjuster.adjust_and_filter(r)
        })
        .map_err(ba_error)?;
    let positioning_converged =
        positioning.summary.iterations < positioning_options.solver.max_iterations;
    let mut incremental = false;
    let too_small =
        (registered.len() as f64) < options.incremental.min_global_fraction * matched as f64;
    if options.incremental.enabled
        && (options.incremental.always || too_small || !positioning_converged)
    {
        stages.start("incremental");
        if let Some(mut seed) = seed_reconstruction(&input, &relative_poses, &options.incremental) {
            seed.retriangulate(options);
            let mut seed_adjuster = Adjuster::new(options, matched, INTRINSICS_FROM_IMAGES);
            seed_adjuster
                .adjust_and_filter(&mut seed)
                .map_err(ba_error)?;
            let schedule = Schedule {
                max_passes: 4 * matched,
                growth: Some(options.incremental.growth_per_bundle_adjustment),
            };
            let seed_registration =
                register_remaining_images(&mut seed, &input, options, schedule, |r| {
                    seed_adjuster.adjust_and_filter(r)
                })
                .map_err(ba_error)?;
            let count = |r: &Reconstruction| r.registered.iter().filter(|&&x| x).count();
            if options.incremental.always || count(&seed) >= count(&reconstruction) {
                reconstruction = seed;
                registration = seed_registration;
                adjuster = seed_adjuster;
                incremental = true;
            }
        }
    }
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
        view_graph_pairs,
        rotation_residual_median_deg,
        rejected_pairs,
        tracks: track_stats,
        positioning_observations: observations.len(),
        positioning_dropped_observations: dropped,
        bundle_adjustment_filters: std::mem::take(&mut adjuster.filters),
        small_angle_points_before_bundle_adjustment,
        positioning_iterations: positioning.summary.iterations,
        positioning_linear_start: linear_start_used,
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
