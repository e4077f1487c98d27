//! [`SfmOptions`]: every stage's options with their defaults and sources.

use crate::bridge::bundle_adjustment::BundleAdjustmentOptions;
use crate::bridge::global_positioning::GlobalPositioningOptions;
use crate::bridge::solver::SolverOptions;
use crate::sfm::focal_calibration::FocalCalibrationOptions;
use crate::sfm::incremental::IncrementalOptions;
use crate::sfm::registration::RegistrationOptions;
use crate::sfm::relative_pose::RelativePoseOptions;
use crate::sfm::rotation_averaging::RotationAveragingOptions;
use crate::sfm::sanity::SanityOptions;
use crate::sfm::tracks::TrackOptions;

/// Every stage's options. Defaults are GLOMAP's unless a field says otherwise.
#[derive(Clone, Debug)]
pub struct SfmOptions {
    /// Five-point MSAC and the view-graph filter (GLOMAP: 1 px, ratio 0.25; 15 inliers, COLMAP's
    /// floor, where GLOMAP has 30).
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
    /// Start global positioning from [`linear_positions`](crate::bridge::global_positioning::linear_positions) (centres and points that meet the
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
    /// Function tolerance 1e-4 (GLOMAP: 1e-5; the early rounds' value, see
    /// `early_round_function_tolerance`) for the final solve too. *Chosen*: after retriangulation
    /// the final solve crawls as the early rounds do (trust-region ratio 2, Huber's linear zone):
    /// on ethiopian-head with masks iterations 9–46 lowered the cost by 0.05%, at 17 ms each.
    /// Measured (release, 2026-12-20, `sfm_speed default,ftol1e-4`): ethiopian-head masked 2.72 →
    /// 1.78 s (0.149° → 0.145° from COLMAP's model), sacre-coeur 0.81 → 0.42 s (0.079° →
    /// 0.061°), british_museum 0.78 → 0.72 s (0.400° → 0.404°), nerf-chair 1.165° → 1.166° and
    /// without its prior 0.809° → 0.808° from the exact poses; statue, ET, lund within 0.05°.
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
    /// Function tolerance of each BA round before retriangulation; the final BA takes
    /// `bundle_adjustment.solver.function_tolerance` (1e-4 too, see there). *Chosen*: 1e-4. An early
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
    /// ([`crate::sfm::view_graph::AMBIGUOUS_CONFIGS`]) when they lie on no cycle of the verified view
    /// graph (a bridge). Their essential-matrix pose is ambiguous, and rotation averaging cannot
    /// check a bridge against anything, so a wrong one rotates everything behind it. *Chosen*
    /// (GLOMAP has no such rule): true, after nerf-chair, where one such bridge joined two
    /// clusters with a 32° error and left every camera ≈ 3° off after bundle adjustment.
    pub drop_ambiguous_bridges: bool,
    /// Mapping runs after the first, each from the focals that the previous run's bundle
    /// adjustment found for cameras without a prior, while one of them moved by more than
    /// `focal_rerun_min_change` (the run registering the most images is kept). *Chosen*: 2
    /// (Theia's `calibrate_camera_intrinsics` feeds the intrinsics back the same way). Why: on
    /// object-centric captures every optical axis passes near the object's centre, the
    /// configuration in which fundamental matrices do not determine the focal (Bougnoux); the
    /// start (COLMAP's guess 1.2·max(w, h)) is then 10–60% off, and at 1 px the relative poses
    /// lose their inliers and the view graph breaks apart, while bundle adjustment over the
    /// images that do register recovers the focal.
    pub focal_reruns: usize,
    /// See `focal_reruns`; relative change of a focal. *Chosen*: 0.02.
    pub focal_rerun_min_change: f64,
    /// Images the global stages left out, added by absolute pose after the BA rounds
    /// ([`crate::sfm::registration`]).
    pub registration: RegistrationOptions,
    /// The incremental fallback when the global stages hold too little of the capture
    /// ([`crate::sfm::incremental`]); its model is kept when it registers at least as many
    /// images.
    pub incremental: IncrementalOptions,
    /// The gauge of the written model (COLMAP's normalization: camera centres' 10–90% box,
    /// diagonal 10, applied after positioning and before writing) and the checks that refuse a
    /// degenerate model.
    pub sanity: SanityOptions,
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
                        function_tolerance: 1e-4,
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
            focal_reruns: 2,
            focal_rerun_min_change: 0.02,
            registration: RegistrationOptions::default(),
            incremental: IncrementalOptions::default(),
            sanity: SanityOptions::default(),
            seed: 0,
        }
    }
}
