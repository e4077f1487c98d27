//! The global mapper (SPEC §2, GLOMAP's pipeline): view graph from the database → relative poses
//! → rotation averaging → tracks → global positioning → bundle adjustment with filtering and
//! retriangulation → a COLMAP sparse model.
//!
//! Stages keep their own modules; this one only orchestrates them and owns the reconstruction
//! state ([`Reconstruction`] in [`super::filtering`]) between bundle adjustments.

use std::collections::BTreeMap;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Point3, Vector2, Vector3};
use serde::Serialize;

use crate::bridge::bundle_adjustment::BundleAdjustmentOptions;
use crate::bridge::global_positioning::{
    global_positioning, linear_positions, random_positions, BearingObservation,
    GlobalPositioningOptions,
};
use crate::bridge::solver::{LinearSolver, SolverError, SolverOptions};
use crate::geometry::pose_from_rotation_centre;
use crate::ids::Point3DId;
use crate::io::colmap_db::ColmapDatabase;
use crate::io::colmap_model::{Image, Point2D, Point3D, SparseModel};

use super::filtering::{FilterCounts, Reconstruction, TrackPoint};
use super::focal_calibration::{
    calibrate_focals, CalibrationPair, FocalCalibration, FocalCalibrationOptions,
};
use super::relative_pose::{estimate_relative_poses, PairRejection, RelativePoseOptions};
use super::rotation_averaging::{
    average_rotations, RelativeRotation, RotationAveragingError, RotationAveragingOptions,
};
use super::tracks::{build_tracks, TrackOptions, TrackStats};
use super::view_graph::{bridges, load_view_graph, PairSource, ViewGraphError, ViewGraphInput};

/// Every stage's options. Defaults are GLOMAP's unless a field says otherwise.
#[derive(Clone, Debug)]
pub struct SfmOptions {
    /// Five-point MSAC and the view-graph filter (GLOMAP: 1 px, 30 inliers, ratio 0.25).
    pub relative_pose: RelativePoseOptions,
    /// Focal lengths of cameras without a prior from the pairs' fundamental matrices (GLOMAP's
    /// view-graph calibration: Cauchy 0.01; focal ratio bounds 0.25..4 where GLOMAP has 0.1..10).
    pub focal_calibration: FocalCalibrationOptions,
    /// MST + L1 + IRLS (GLOMAP: 5 L1 iterations, σ 5°, 10° edge cut).
    pub rotation_averaging: RotationAveragingOptions,
    /// Union-find tracks (GLOMAP: 10 px same-image conflict, 3..100 views).
    pub tracks: TrackOptions,
    /// Bearing-based positioning (GLOMAP: Huber 0.1, scales ≥ 1e-5, LM ≤ 100 iterations).
    pub positioning: GlobalPositioningOptions,
    /// Start global positioning from [`linear_positions`] (centres and points that meet the
    /// bearings in the least-squares sense, the scales from their ray lengths) instead of
    /// GLOMAP's random cube; the random start stays the fallback when the linear system is
    /// degenerate. *Chosen*: true. Measured (release, 2026-12-13): positioning iterations
    /// sacre-coeur 23 → 18, nerf-chair 9 → 3, lund 101 (the cap) → 21, and the first BA round
    /// of lund 51 → 32 and of the chair 27 → 7 (then with the scale-holding gauge and monotone
    /// LM); models within 0.02° of the random start's (lund, chair), sacre-coeur 0.15° from
    /// COLMAP either way.
    pub positioning_linear_start: bool,
    /// With the linear start, minimize the scales out of positioning
    /// (`GlobalPositioningOptions::eliminate_scales`). *Chosen*: true. That option's trouble was
    /// the random start (another trajectory, stalls on lund); from the linear start it converged
    /// to the same model: positioning iterations sacre-coeur 18 → 5 (0.14 → 0.02 s), lund
    /// 21 → 12, chair 3 → 2, poses within 0.06° (lund) and 0.002° (sacre-coeur, chair).
    pub linear_start_eliminates_scales: bool,
    /// The linear start needs an eigenvector of a dense 3n × 3n matrix (n registered images);
    /// above this many images the random start is used. *Chosen*: 300 (a 900 × 900 symmetric
    /// eigenproblem, well under a second).
    pub positioning_linear_start_max_images: usize,
    /// Half edge of the cube in which centres and points start, world units (GLOMAP: 100).
    pub positioning_init_half_extent: f64,
    /// Observations whose bearing is farther than this from the positioned ray are dropped after
    /// positioning, degrees (GLOMAP `max_angle_error`: 1°).
    pub max_angular_error_deg: f64,
    /// Bundle adjustment: Huber 1 px, first pose fixed, focal and distortion refined, principal
    /// point fixed, ≤ 200 iterations (GLOMAP), and Ceres `use_nonmonotonic_steps`, which GLOMAP
    /// and Ceres leave off. *Chosen*: with unknown focals, long-focal cameras leave a curved
    /// focal–depth valley (and the free scale of the first-pose gauge a flat one) that monotone
    /// LM follows in short steps of nearly constant length, trust-region ratio ≈ 2/3 and 0.1%
    /// cost decrease per iteration; a step that raises the cost for a while crosses it.
    /// Measured (release, 2026-12-13, with the focal calibration and the linear positioning
    /// start): sacre-coeur BA iterations 51/5/2 → 24/4/2 (models 0.02° apart), lund 47/7/6 →
    /// 29/6/5 (0.01°), nerf-chair 7/1 → 6/1 (identical). Holding the scale as well
    /// (`Gauge::FirstPoseAndScale`) converged as fast but costs 4× per linear solve: its
    /// 2-dof translation block forces Ceres' dynamic Schur eliminator.
    pub bundle_adjustment: BundleAdjustmentOptions,
    /// Bundle adjustment solves its reduced camera system densely (Ceres DENSE_SCHUR) instead of
    /// with `bundle_adjustment.solver.linear_solver` when at most this many images are registered;
    /// so does global positioning with eliminated scales (instead of
    /// `positioning.eliminated_linear_solver`).
    /// *Chosen*: 100, after Ceres' guidance (DENSE_SCHUR for up to about a hundred cameras); the
    /// mapper then gives the same model (lund, 29 images: identical poses) in 0.7× the BA time.
    /// 0 never switches.
    pub dense_schur_max_images: usize,
    /// Each BA round first solves with the rotations held, then with everything free (GLOMAP's
    /// staged bundle adjustment, `GlobalMapper::Solve` 6.1/6.2). *Chosen*: false (our
    /// pre-existing behaviour). Measured on sacre-coeur (release, 2026-12-13): staged took 2× the
    /// BA time (the second stage ran into the 200-iteration cap) and ended 14° from COLMAP's
    /// rotations instead of 6°; on the chair and lund it changed nothing that mattered.
    pub staged_bundle_adjustment: bool,
    /// Points observed by fewer images stay out of bundle adjustment (they keep their position).
    /// GLOMAP uses 3 (`BundleAdjusterOptions::min_num_view_per_track`); *chosen*: 2 (every point
    /// of the model is refined). 3 gave the same poses on sacre-coeur (0.14°) at a higher
    /// reprojection error (0.59 vs 0.54 px) and no speed-up.
    pub bundle_adjustment_min_track_length: usize,
    /// Iteration cap of each BA round before retriangulation; the final BA keeps
    /// `bundle_adjustment.solver.max_iterations` (200). GLOMAP caps every BA at 200. *Chosen*: 50.
    /// The early rounds only prepare the filtering: their outliers (observations in Huber's
    /// linear zone, which Ceres treats by reweighting, hence linear convergence) make them crawl
    /// at ≈ 0.01% cost decrease per iteration long before the 1e-5 function tolerance stops
    /// them. Measured (release, 2026-12-13): sacre-coeur BA iterations 85/109/13/55 → 51/51/51/13,
    /// mapper 1.98 → 1.10 s, 643 → 645 points, 0.539 → 0.526 px, rotations vs COLMAP 6.35° →
    /// 6.77° mean (the scene's per-image intrinsics leave a flat valley: other tolerances land
    /// 6.2–8° from COLMAP too); lund 82/9/7 → 51/38/8, poses within 0.004° (max 0.012°), 1,417 →
    /// 1,415 points, 0.471 px; nerf-chair unchanged (33 iterations).
    pub early_round_max_iterations: usize,
    /// Drop points whose largest ray angle (after positioning) is below
    /// `min_triangulation_angle_deg` before the first BA, instead of only in the filter after
    /// it. *Chosen* (GLOMAP filters them after BA only): true. Such points barely constrain the
    /// poses, and with a free gauge scale and few rays they slide along their rays towards
    /// infinity: LM keeps taking steps of the same length on them at ≈ 0.1% cost decrease per
    /// iteration, so the round runs into its iteration cap, and the filter removes them anyway.
    pub drop_small_angle_points_before_bundle_adjustment: bool,
    /// Function tolerance of each BA round before retriangulation; the final BA keeps
    /// `bundle_adjustment.solver.function_tolerance` (1e-5, GLOMAP). *Chosen*: 1e-4. An early
    /// round only prepares the filter, and after its large steps it spends its last iterations
    /// on relative decreases between 1e-5 and 1e-4 (sacre-coeur's first round: iterations 10–24
    /// lowered the cost by 0.03%). Measured (release, 2026-12-13): BA iterations sacre-coeur
    /// 24/4/2 → 10/3/2, lund 29/6/5 → 21/4/7, nerf-chair 6/1 unchanged; poses within 0.004°
    /// (sacre-coeur), 0.015° (lund), 0.001° (chair).
    pub early_round_function_tolerance: f64,
    /// Rounds of BA + filtering before retriangulation (GLOMAP: 3).
    pub bundle_adjustment_rounds: usize,
    /// The rounds stop early when a filter pass removes at most this fraction of the
    /// observations for their reprojection error (GLOMAP: 1e-3, "fewer than 0.1% tracks are
    /// filtered, stop the iteration").
    pub min_filtered_fraction_for_next_round: f64,
    /// Observations with a larger reprojection error are dropped after each BA, pixels. GLOMAP
    /// states its threshold in normalized units (1e-2); we use COLMAP's mapper value in pixels,
    /// 4 px (`Mapper.filter_max_reproj_error`), which does not depend on the focal length.
    pub max_reprojection_error_px: f64,
    /// Points whose largest ray angle is smaller are dropped after each BA, degrees (COLMAP
    /// `Mapper.filter_min_tri_angle`: 1.5°).
    pub min_triangulation_angle_deg: f64,
    /// Images observing fewer points are left out of BA and of the model. *Chosen*: 6, twice what
    /// a pose needs, so a nearly unconstrained image cannot drag the solve (COLMAP registers an
    /// image only with ≥ 30 PnP inliers; global SfM has no such gate, so this one is lax).
    pub min_observations_per_image: usize,
    /// Retriangulate tracks that lost their point, then BA again (GLOMAP: true).
    pub retriangulate: bool,
    /// Drop image pairs that COLMAP classified as planar or panoramic
    /// ([`super::view_graph::AMBIGUOUS_CONFIGS`]) when they lie on no cycle of the verified view
    /// graph (a bridge). Their essential-matrix pose is ambiguous, and rotation averaging cannot
    /// check a bridge against anything, so a wrong one rotates everything behind it. *Chosen*
    /// (GLOMAP has no such rule): true, after nerf-chair, where one such bridge joined two
    /// clusters with a 32° error and left every camera ≈ 3° off after bundle adjustment.
    pub drop_ambiguous_bridges: bool,
    /// Seed of the random positioning start (relative-pose MSAC has its own in `relative_pose`).
    pub seed: u64,
}

impl Default for SfmOptions {
    fn default() -> Self {
        SfmOptions {
            relative_pose: RelativePoseOptions::default(),
            focal_calibration: FocalCalibrationOptions::default(),
            rotation_averaging: RotationAveragingOptions::default(),
            tracks: TrackOptions::default(),
            positioning: GlobalPositioningOptions::default(),
            positioning_linear_start: true,
            positioning_linear_start_max_images: 300,
            linear_start_eliminates_scales: true,
            positioning_init_half_extent: 100.0,
            max_angular_error_deg: 1.0,
            bundle_adjustment: {
                let defaults = BundleAdjustmentOptions::default();
                BundleAdjustmentOptions {
                    solver: SolverOptions {
                        use_nonmonotonic_steps: true,
                        ..defaults.solver.clone()
                    },
                    ..defaults
                }
            },
            dense_schur_max_images: 100,
            staged_bundle_adjustment: false,
            bundle_adjustment_min_track_length: 2,
            early_round_max_iterations: 50,
            drop_small_angle_points_before_bundle_adjustment: true,
            early_round_function_tolerance: 1e-4,
            bundle_adjustment_rounds: 3,
            min_filtered_fraction_for_next_round: 1e-3,
            max_reprojection_error_px: 4.0,
            min_triangulation_angle_deg: 1.5,
            min_observations_per_image: 6,
            retriangulate: true,
            drop_ambiguous_bridges: true,
            seed: 0,
        }
    }
}

/// Whether to draw a spinner per stage on stderr (hidden anyway when stderr is not a terminal).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    Hidden,
    Stderr,
}

/// Why the mapper stopped without a model.
#[derive(Debug, thiserror::Error)]
pub enum SfmError {
    #[error(transparent)]
    Input(#[from] ViewGraphError),
    #[error(
        "{database}: the view graph is empty: {loaded} image pairs loaded, none kept ({reasons})"
    )]
    EmptyViewGraph {
        database: String,
        loaded: usize,
        reasons: String,
    },
    #[error("{database}: rotation averaging: {source}")]
    RotationAveraging {
        database: String,
        source: RotationAveragingError,
    },
    #[error("{database}: no track spans {min_views} or more registered images ({stats:?})")]
    NoTracks {
        database: String,
        min_views: usize,
        stats: TrackStats,
    },
    #[error("{database}: {stage}: {source}")]
    Solver {
        database: String,
        stage: &'static str,
        source: SolverError,
    },
    #[error("{database}: {stage}: {what}")]
    Degenerate {
        database: String,
        stage: &'static str,
        what: String,
    },
}

/// Wall time of one stage.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// What `sfm.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct SfmStats {
    pub database: String,
    pub input_images: usize,
    pub registered_images: usize,
    pub points: usize,
    pub observations: usize,
    pub mean_track_length: f64,
    /// Mean over points of each point's mean reprojection error, pixels (as COLMAP reports it).
    pub mean_reprojection_error_px: f64,
    pub pair_source: PairSource,
    /// Pairs read from the database (with at least one match).
    pub input_pairs: usize,
    /// Pairs in the final view graph (kept by rotation averaging).
    pub view_graph_pairs: usize,
    /// Pairs left out, by reason: while loading (two-view configuration), by relative-pose
    /// estimation, and by rotation averaging.
    pub rejected_pairs: BTreeMap<String, usize>,
    pub tracks: TrackStats,
    pub positioning_observations: usize,
    /// Observations dropped after positioning for an angular error above the threshold.
    pub positioning_dropped_observations: usize,
    /// What each BA round's filter removed, in order (the last entry follows retriangulation).
    pub bundle_adjustment_filters: Vec<FilterCounts>,
    /// Points dropped before the first BA for a triangulation angle below the filter's
    /// threshold (see `SfmOptions::drop_small_angle_points_before_bundle_adjustment`).
    pub small_angle_points_before_bundle_adjustment: usize,
    /// Levenberg–Marquardt iterations of global positioning and of each bundle adjustment, in
    /// order (Ceres `summary.iterations.size()`).
    pub positioning_iterations: usize,
    /// Whether positioning started from the linear solution (else from random positions).
    pub positioning_linear_start: bool,
    pub bundle_adjustment_iterations: Vec<usize>,
    pub retriangulated_points: usize,
    /// Cameras whose focal length the view-graph calibration set (see `focal_calibration`).
    pub calibrated_cameras: usize,
    pub stage_seconds: Vec<StageTime>,
    pub wall_seconds: f64,
    pub warnings: Vec<String>,
}

impl std::fmt::Display for SfmStats {
    /// The summary `glomesh sfm` prints: one fact per line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "database     {}", self.database)?;
        writeln!(
            f,
            "images       {} registered of {}",
            self.registered_images, self.input_images
        )?;
        writeln!(
            f,
            "pairs        {} in the view graph of {} loaded ({:?})",
            self.view_graph_pairs, self.input_pairs, self.pair_source
        )?;
        for (reason, count) in &self.rejected_pairs {
            writeln!(f, "  rejected   {count} {reason}")?;
        }
        writeln!(
            f,
            "points       {} ({} observations, mean track length {:.3})",
            self.points, self.observations, self.mean_track_length
        )?;
        writeln!(
            f,
            "reprojection {:.3} px mean",
            self.mean_reprojection_error_px
        )?;
        let stages: Vec<String> = self
            .stage_seconds
            .iter()
            .map(|s| format!("{} {:.2}", s.stage, s.seconds))
            .collect();
        writeln!(
            f,
            "time         {:.2} s ({})",
            self.wall_seconds,
            stages.join(", ")
        )
    }
}

/// The model (registered images only, grey points; see [`super::colour::colour_points`]) and its
/// statistics.
#[derive(Clone, Debug)]
pub struct SfmResult {
    pub model: SparseModel,
    pub stats: SfmStats,
}

struct Stages {
    bar: ProgressBar,
    started: Instant,
    stage_started: Instant,
    current: &'static str,
    times: Vec<StageTime>,
}

impl Stages {
    fn new(progress: Progress) -> Self {
        let bar = match progress {
            Progress::Hidden => ProgressBar::hidden(),
            Progress::Stderr => {
                let bar = ProgressBar::new_spinner();
                if let Ok(style) = ProgressStyle::with_template("{spinner} sfm: {msg} ({elapsed})")
                {
                    bar.set_style(style);
                }
                bar.enable_steady_tick(std::time::Duration::from_millis(200));
                bar
            }
        };
        let now = Instant::now();
        Stages {
            bar,
            started: now,
            stage_started: now,
            current: "",
            times: Vec::new(),
        }
    }

    fn start(&mut self, stage: &'static str) {
        self.finish_stage();
        self.current = stage;
        self.stage_started = Instant::now();
        self.bar.set_message(stage);
    }

    fn finish_stage(&mut self) {
        if !self.current.is_empty() {
            self.times.push(StageTime {
                stage: self.current,
                seconds: self.stage_started.elapsed().as_secs_f64(),
            });
            self.current = "";
        }
    }
}

impl Drop for Stages {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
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

/// Runs the whole global mapper on `database`.
pub fn run_global_sfm(
    database: &ColmapDatabase,
    options: &SfmOptions,
    progress: Progress,
) -> Result<SfmResult, SfmError> {
    let db_name = database.path().display().to_string();
    let mut stages = Stages::new(progress);

    stages.start("load");
    let mut input = load_view_graph(database)?;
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
    let with_matches: Vec<bool> = {
        let mut seen = vec![false; input.images.len()];
        for p in &input.pairs {
            seen[p.i] = true;
            seen[p.j] = true;
        }
        seen
    };
    let left_out = (0..input.images.len())
        .filter(|&i| with_matches[i] && rotations.cams_from_world[i].is_none())
        .count();
    if left_out > 0 {
        warnings.push(format!(
            "{left_out} matched images lie outside the largest connected component of the view \
             graph and are not registered"
        ));
    }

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
    };

    stages.start("bundle adjustment");
    let mut small_angle_points_before_bundle_adjustment = 0;
    if options.drop_small_angle_points_before_bundle_adjustment {
        small_angle_points_before_bundle_adjustment =
            reconstruction.drop_small_angle_points(options.min_triangulation_angle_deg);
    }
    let mut ba_options = options.bundle_adjustment.clone();
    if registered.len() <= options.dense_schur_max_images {
        ba_options.solver.linear_solver = LinearSolver::DenseSchur;
    }
    let mut filters = Vec::new();
    let mut ba_iterations = Vec::new();
    let ba_error = |source| SfmError::Solver {
        database: db_name.clone(),
        stage: "bundle adjustment",
        source,
    };
    let run_ba = |reconstruction: &mut Reconstruction,
                  ba_iterations: &mut Vec<usize>,
                  staged: bool,
                  max_iterations: usize,
                  function_tolerance: f64|
     -> Result<(), SolverError> {
        let mut stage_options = ba_options.clone();
        stage_options.solver.max_iterations = max_iterations;
        stage_options.solver.function_tolerance = function_tolerance;
        // Staged (GLOMAP): positions first with the rotations held, then everything.
        let stages: &[bool] = if staged { &[false, true] } else { &[true] };
        for &refine_rotations in stages {
            stage_options.refine_rotations = refine_rotations && ba_options.refine_rotations;
            let summary = reconstruction.bundle_adjust(
                &stage_options,
                options.min_observations_per_image,
                options.bundle_adjustment_min_track_length,
            )?;
            ba_iterations.extend(summary.map(|s| s.iterations));
        }
        Ok(())
    };
    for _ in 0..options.bundle_adjustment_rounds {
        run_ba(
            &mut reconstruction,
            &mut ba_iterations,
            options.staged_bundle_adjustment,
            options.early_round_max_iterations,
            options.early_round_function_tolerance,
        )
        .map_err(ba_error)?;
        let observations_before = reconstruction.num_observations();
        let counts = reconstruction.filter(options);
        // GLOMAP stops the rounds once the reprojection filter removes almost nothing: the next
        // BA would start at (nearly) its own optimum. Points dropped for a small triangulation
        // angle do not count, as in GLOMAP, which applies that filter only after the rounds;
        // removing such weak points barely moves the others.
        let removed = counts.observations_reprojection as f64;
        filters.push(counts);
        if removed <= options.min_filtered_fraction_for_next_round * observations_before as f64 {
            break;
        }
    }
    let mut retriangulated = 0;
    if options.retriangulate {
        stages.start("retriangulation");
        retriangulated = reconstruction.retriangulate(options);
        stages.start("bundle adjustment (final)");
        run_ba(
            &mut reconstruction,
            &mut ba_iterations,
            false,
            ba_options.solver.max_iterations,
            ba_options.solver.function_tolerance,
        )
        .map_err(ba_error)?;
        filters.push(reconstruction.filter(options));
    }
    reconstruction.drop_weak_images(options.min_observations_per_image);

    stages.start("model");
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
    let observations_total = model.num_observations();
    // COLMAP's `ComputeMeanReprojectionError`: the mean over points of each point's error.
    let mean_error =
        model.points.values().map(|p| p.error).sum::<f64>() / model.points.len().max(1) as f64;
    stages.finish_stage();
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
        rejected_pairs,
        tracks: track_stats,
        positioning_observations: observations.len(),
        positioning_dropped_observations: dropped,
        bundle_adjustment_filters: filters,
        small_angle_points_before_bundle_adjustment,
        positioning_iterations: positioning.summary.iterations,
        positioning_linear_start: linear_start_used,
        bundle_adjustment_iterations: ba_iterations,
        retriangulated_points: retriangulated,
        calibrated_cameras,
        stage_seconds: std::mem::take(&mut stages.times),
        wall_seconds: stages.started.elapsed().as_secs_f64(),
        warnings,
    };
    Ok(SfmResult { model, stats })
}

/// Grey, as COLMAP leaves points it has no colour for.
const GREY: [u8; 3] = [128, 128, 128];

/// The sparse model of the registered images: every keypoint as a `Point2D`, points numbered from
/// 1 in track order, each point's error its mean reprojection error.
fn to_model(input: &ViewGraphInput, reconstruction: &Reconstruction) -> SparseModel {
    let mut model = SparseModel::default();
    let mut points2d: Vec<Vec<Point2D>> = reconstruction
        .keypoints
        .iter()
        .map(|kps| {
            kps.iter()
                .map(|xy: &Vector2<f64>| Point2D {
                    xy: *xy,
                    point3d_id: None,
                })
                .collect()
        })
        .collect();
    let mut next_id = 1u64;
    for point in reconstruction.points.iter().flatten() {
        let observations: Vec<_> = point
            .observations
            .iter()
            .filter(|(image, _)| reconstruction.registered[*image])
            .copied()
            .collect();
        if observations.len() < 2 {
            continue;
        }
        let id = Point3DId(next_id);
        next_id += 1;
        let error = observations
            .iter()
            .map(|&(image, k)| reconstruction.reprojection_error(image, k, &point.xyz))
            .sum::<f64>()
            / observations.len() as f64;
        let mut track = Vec::with_capacity(observations.len());
        for &(image, k) in &observations {
            if let Some(p) = points2d[image].get_mut(k as usize) {
                p.point3d_id = Some(id);
            }
            track.push((input.images[reconstruction.images[image]].id, k));
        }
        model.points.insert(
            id,
            Point3D {
                xyz: Vector3::from(point.xyz),
                rgb: GREY,
                error,
                track,
            },
        );
    }
    for (k, &i) in reconstruction.images.iter().enumerate() {
        if !reconstruction.registered[k] {
            continue;
        }
        let db_image = &input.images[i];
        let camera = &reconstruction.cameras[reconstruction.image_camera[k]];
        model.cameras.insert(camera.id, camera.clone());
        model.images.insert(
            db_image.id,
            Image {
                id: db_image.id,
                camera_id: db_image.camera_id,
                name: db_image.name.clone(),
                cam_from_world: reconstruction.cams_from_world[k],
                points2d: std::mem::take(&mut points2d[k]),
            },
        );
    }
    model
}
