//! [`SfmStats`]: what `sfm.json` holds, and its summary for the terminal.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::sfm::filtering::FilterCounts;
use crate::sfm::registration::RegistrationStats;
use crate::sfm::sanity::ModelHealth;
use crate::sfm::tracks::TrackStats;
use crate::sfm::view_graph::PairSource;

/// Wall time of one stage.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// One mapping run's focal lengths: per camera without a prior (id, start px, after bundle
/// adjustment px), and what the run registered.
#[derive(Clone, Debug, Serialize)]
pub struct FocalRun {
    pub cameras: Vec<(u32, f64, f64)>,
    pub registered_images: usize,
    pub points: usize,
}

impl FocalRun {
    /// The largest |adjusted / start − 1| over the cameras (0 with none).
    pub fn max_relative_change(&self) -> f64 {
        self.cameras
            .iter()
            .map(|&(_, start, adjusted)| (adjusted / start - 1.0).abs())
            .fold(0.0, f64::max)
    }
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
    /// Median over the kept pairs of the angle between the pair's relative rotation and the
    /// averaged rotations', degrees.
    pub rotation_residual_median_deg: f64,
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
    /// Images added by absolute pose after the global stages (or, with `incremental`, after
    /// the seed pair).
    pub registration: RegistrationStats,
    /// Whether the model comes from the incremental fallback (`SfmOptions::incremental`).
    pub incremental: bool,
    /// RMS spread of the registered camera centres before and after each bundle adjustment, in
    /// order (equal: the gauge holds the scale).
    pub bundle_adjustment_camera_spreads: Vec<[f64; 2]>,
    /// The written model's checks (camera spread over depth, points in front, median angle).
    pub health: ModelHealth,
    /// The mapping runs in order: the first from the database's (or calibrated) focals, each
    /// rerun from the previous run's adjusted focals (see `SfmOptions::focal_reruns`).
    pub focal_runs: Vec<FocalRun>,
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
        // Each camera without a prior: its focal through the runs, and the last run's change as
        // how well the focal is determined (a focal the data pins comes back to itself).
        if let Some(first) = self.focal_runs.first() {
            for (k, &(id, start, _)) in first.cameras.iter().enumerate() {
                let steps: Vec<String> = self
                    .focal_runs
                    .iter()
                    .filter_map(|run| run.cameras.get(k))
                    .map(|&(_, _, adjusted)| format!("{adjusted:.1}"))
                    .collect();
                let last = self.focal_runs.last().and_then(|r| r.cameras.get(k));
                let change = last.map_or(0.0, |&(_, s, a)| 100.0 * (a / s - 1.0).abs());
                writeln!(
                    f,
                    "focal        camera {id}: {start:.1} -> {} px (last run moved it {change:.1}%)",
                    steps.join(" -> ")
                )?;
            }
        }
        if self.incremental {
            writeln!(
                f,
                "mapper       incremental: {} images by absolute pose after the seed pair",
                self.registration.registered
            )?;
        } else if self.registration.registered > 0 {
            writeln!(
                f,
                "registered   {} of the {} images the global stages left out, by absolute pose",
                self.registration.registered, self.registration.candidates
            )?;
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
