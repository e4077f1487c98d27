//! The global stages of the mapper (SPEC §2, GLOMAP): rotation averaging, tracks, global
//! positioning, the bundle adjustment rounds, and the registration of the images they left out.

use std::collections::BTreeMap;

use nalgebra::Point3;

use crate::bridge::global_positioning::{
    global_positioning, linear_positions, random_positions, BearingObservation,
};
use crate::bridge::solver::LinearSolver;
use crate::camera::Camera;
use crate::geometry::pose_from_rotation_centre;
use crate::sfm::filtering::{Reconstruction, TrackPoint};
use crate::sfm::registration::{register_remaining_images, RegistrationStats, Schedule};
use crate::sfm::relative_pose::RelativePose;
use crate::sfm::rotation_averaging::{average_rotations, RelativeRotation};
use crate::sfm::tracks::{build_tracks, TrackStats};
use crate::sfm::view_graph::ViewGraphInput;

use super::adjust::Adjuster;
use super::stages::Stages;
use super::{SfmError, SfmOptions};

/// What the global stages report besides their model.
#[derive(Clone, Debug, Default)]
pub(super) struct GlobalSummary {
    pub view_graph_pairs: usize,
    pub rotation_residual_median_deg: f64,
    /// Images that rotation averaging registered (the largest component).
    pub rotation_averaging_images: usize,
    pub tracks: TrackStats,
    pub positioning_observations: usize,
    pub positioning_dropped_observations: usize,
    pub positioning_iterations: usize,
    pub positioning_linear_start: bool,
    pub positioning_converged: bool,
    pub small_angle_points_before_bundle_adjustment: usize,
}

/// The global model after its bundle adjustment rounds and registration.
pub(super) struct GlobalModel<'a> {
    pub reconstruction: Reconstruction,
    pub adjuster: Adjuster<'a>,
    pub registration: RegistrationStats,
    pub summary: GlobalSummary,
}

/// Runs the global stages on the verified relative poses; pairs they drop are counted into
/// `rejected_pairs`.
pub(super) fn global_stages<'a>(
    input: &ViewGraphInput,
    cameras: &[&Camera],
    relative_poses: &[RelativePose],
    options: &'a SfmOptions,
    stages: &mut Stages,
    db_name: &str,
    rejected_pairs: &mut BTreeMap<String, usize>,
) -> Result<GlobalModel<'a>, SfmError> {
    let db_name = db_name.to_string();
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
    let global_schedule = Schedule {
        max_passes: options.registration.max_passes,
        growth: None,
    };
    let registration =
        register_remaining_images(&mut reconstruction, input, options, global_schedule, |r| {
            adjuster.adjust_and_filter(r)
        })
        .map_err(ba_error)?;
    let summary = GlobalSummary {
        view_graph_pairs,
        rotation_residual_median_deg,
        rotation_averaging_images: registered.len(),
        tracks: track_stats,
        positioning_observations: observations.len(),
        positioning_dropped_observations: dropped,
        positioning_iterations: positioning.summary.iterations,
        positioning_linear_start: linear_start_used,
        positioning_converged: positioning.summary.iterations
            < positioning_options.solver.max_iterations,
        small_angle_points_before_bundle_adjustment,
    };
    Ok(GlobalModel {
        reconstruction,
        adjuster,
        registration,
        summary,
    })
}
