//! Bundle adjustment of the SfM model before joint training: Levenberg–Marquardt (Ceres, through
//! the bridge) on the poses and track points with the joint term's own loss — Huber δ = 1 px,
//! intrinsics fixed, first pose fixed (SPEC §2.5 / §4) — in rounds that drop the observations
//! reprojecting beyond a threshold, as COLMAP's and GLOMAP's mappers do; the first round under a
//! Cauchy loss ([`PreBundleOptions::first_round_loss`]).
//!
//! Why: L_BA is the same objective, but Adam minimizes it badly. Its per-coordinate steps of
//! ≈ lr follow the object-centric rotation–translation valley (a rotation and the matching
//! sideways shift barely move the projections) slowly and without curvature, so from poses 1–2°
//! off, 1,000 steps on nerf-chair ended 1.44° from GT where Ceres on the same tracks reaches
//! 0.54°, and 0.30° once the ≈ 900 observations above 4 px are dropped (issue 6, README). A model
//! that is already bundle-adjusted (any `glomesh sfm` output) moves by its solver's tolerance.
//! The photometric term then refines from the sparse optimum.

use std::collections::BTreeMap;

use nalgebra::Point3;

use crate::bridge::bundle_adjustment::{bundle_adjust, BundleAdjustmentOptions, Observation};
use crate::bridge::solver::{Loss, SolverError};
use crate::ids::{CameraId, ImageId, Point3DId};
use crate::io::colmap_model::SparseModel;

/// Options of [`bundle_adjust_model`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreBundleOptions {
    /// Rounds of BA, each followed by dropping the observations above
    /// [`Self::max_reprojection_error_px`]; 0 turns the stage off. Default 3 (SPEC §2.5: "3
    /// rounds of BA + filtering"). On nerf-chair from perturbed poses the rounds give 0.54°,
    /// 0.31°, 0.30° mean rotation error (README, issue 6); later rounds drop ≤ 1 observation.
    pub rounds: u32,
    /// Observations reprojecting farther than this after a round are dropped, pixels of the
    /// model's images. Default 4 (COLMAP `filter_max_reproj_error`).
    pub max_reprojection_error_px: f64,
    /// Loss of the first round; later rounds use L_BA's Huber δ = 1 px. Default Cauchy, scale
    /// 1 px (Ceres `CauchyLoss(1.0)`): tracks triangulated from poses 1–2° off hold ≈ 10% of
    /// observations far beyond 4 px, and under Huber their linear pull drags a few images into
    /// a wrong basin that the filtering then locks in (nerf-chair, 800×800 SIFT tracks from a
    /// 60 px triangulation: Huber in every round 0.182° mean / 4.49° max / ATE 0.63%, Cauchy
    /// first 0.085° / 0.21° / 0.11%; README, issue 6). Cauchy's influence falls off beyond
    /// the scale, so they barely pull; once they are filtered out, Huber refines.
    pub first_round_loss: Loss,
}

impl Default for PreBundleOptions {
    fn default() -> Self {
        Self {
            rounds: 3,
            max_reprojection_error_px: 4.0,
            first_round_loss: Loss::Cauchy(1.0),
        }
    }
}

/// What one round did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PreBundleRound {
    pub iterations: usize,
    /// Observations in this round's problem.
    pub observations: usize,
    /// Median reprojection error after the round's solve, px.
    pub median_error_px: f64,
    /// Observations dropped after the solve.
    pub dropped: usize,
}

/// The stage's summary (in `metrics.json`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct PreBundleReport {
    pub rounds: Vec<PreBundleRound>,
    /// Points left with fewer than two observations and removed (COLMAP's rule).
    pub points_removed: usize,
    /// Wall time of the stage, seconds.
    pub seconds: f64,
}

/// Failures of the stage.
#[derive(Debug, thiserror::Error)]
pub enum PreBundleError {
    #[error("image {image:?} uses camera {camera:?}, which the model does not hold")]
    MissingCamera { image: ImageId, camera: CameraId },
    #[error("track of point {point:?} names image {image:?}, which the model does not hold")]
    MissingImage { point: Point3DId, image: ImageId },
    #[error("track of point {point:?} names keypoint {index} of image {image:?}, which has {len}")]
    MissingKeypoint {
        point: Point3DId,
        image: ImageId,
        index: u32,
        len: usize,
    },
    #[error("bundle adjustment before training: {0}")]
    Solver(#[from] SolverError),
}

/// Refines `model`'s poses and points in place (intrinsics kept), drops the observations above
/// the threshold after every round from the tracks and the images' keypoint links, and removes
/// the points left with fewer than two observations. Images keep their order; the first is the
/// gauge, and every round keeps the input's scale (the bundle adjustment's
/// [`Gauge::FirstPose`](crate::bridge::bundle_adjustment::Gauge::FirstPose) restores it).
pub fn bundle_adjust_model(
    model: &mut SparseModel,
    options: &PreBundleOptions,
) -> Result<PreBundleReport, PreBundleError> {
    let start = std::time::Instant::now();
    let mut report = PreBundleReport::default();
    if options.rounds == 0 || model.points.is_empty() {
        return Ok(report);
    }
    let camera_slot: BTreeMap<_, _> = model
        .cameras
        .keys()
        .enumerate()
        .map(|(i, id)| (*id, i))
        .collect();
    let mut cameras: Vec<_> = model.cameras.values().cloned().collect();
    let image_ids: Vec<ImageId> = model.images.keys().copied().collect();
    let image_slot: BTreeMap<_, _> = image_ids
        .iter()
        .enumerate()
        .map(|(i, id)| (*id, i))
        .collect();
    let image_camera = model
        .images
        .values()
        .map(|image| {
            camera_slot
                .get(&image.camera_id)
                .copied()
                .ok_or(PreBundleError::MissingCamera {
                    image: image.id,
                    camera: image.camera_id,
                })
        })
        .collect::<Result<Vec<usize>, _>>()?;
    let point_ids: Vec<Point3DId> = model.points.keys().copied().collect();
    for (&point, p) in &model.points {
        for &(image, index) in &p.track {
            let Some(img) = model.images.get(&image) else {
                return Err(PreBundleError::MissingImage { point, image });
            };
            if index as usize >= img.points2d.len() {
                return Err(PreBundleError::MissingKeypoint {
                    point,
                    image,
                    index,
                    len: img.points2d.len(),
                });
            }
        }
    }
    let mut poses: Vec<_> = model.images.values().map(|i| i.cam_from_world).collect();
    let mut points: Vec<_> = model.points.values().map(|p| p.xyz).collect();
    let huber = BundleAdjustmentOptions {
        refine_focal: false,
        refine_extra: false,
        ..Default::default()
    };
    let first = BundleAdjustmentOptions {
        loss: options.first_round_loss,
        ..huber.clone()
    };
    let pixel = |image: ImageId, index: u32| model.images[&image].points2d[index as usize].xy;
    let mut tracks: Vec<Vec<(ImageId, u32)>> =
        model.points.values().map(|p| p.track.clone()).collect();
    let (image_slot, pixel) = (&image_slot, &pixel);
    for round in 0..options.rounds {
        let ba_options = if round == 0 { &first } else { &huber };
        let observations: Vec<Observation> = tracks
            .iter()
            .enumerate()
            .filter(|(_, track)| track.len() >= 2)
            .flat_map(|(p, track)| {
                track.iter().map(move |&(image, index)| Observation {
                    image: image_slot[&image],
                    point: p,
                    pixel: pixel(image, index),
                })
            })
            .collect();
        if observations.is_empty() {
            break;
        }
        let summary = bundle_adjust(
            &mut cameras,
            &image_camera,
            &mut poses,
            &mut points,
            &observations,
            ba_options,
        )?;
        let mut errors = Vec::with_capacity(observations.len());
        let mut dropped = 0;
        for (p, track) in tracks.iter_mut().enumerate() {
            if track.len() < 2 {
                continue;
            }
            track.retain(|&(image, index)| {
                let slot = image_slot[&image];
                let camera = &cameras[image_camera[slot]];
                let error = camera
                    .project((poses[slot] * Point3::from(points[p])).coords)
                    .map_or(f64::INFINITY, |x| (x - pixel(image, index)).norm());
                errors.push(error);
                let keep = error <= options.max_reprojection_error_px;
                dropped += usize::from(!keep);
                keep
            });
        }
        errors.sort_by(f64::total_cmp);
        report.rounds.push(PreBundleRound {
            iterations: summary.iterations,
            observations: observations.len(),
            median_error_px: errors.get(errors.len() / 2).copied().unwrap_or(0.0),
            dropped,
        });
        // A round that dropped nothing changes nothing for the next, unless the loss changes.
        if dropped == 0 && round > 0 {
            break;
        }
    }

    for (image, pose) in model.images.values_mut().zip(&poses) {
        image.cam_from_world = *pose;
    }
    for image in model.images.values_mut() {
        for keypoint in &mut image.points2d {
            keypoint.point3d_id = None;
        }
    }
    for ((id, track), xyz) in point_ids.iter().zip(tracks).zip(points) {
        if track.len() < 2 {
            model.points.remove(id);
            report.points_removed += 1;
            continue;
        }
        for &(image, index) in &track {
            if let Some(img) = model.images.get_mut(&image) {
                img.points2d[index as usize].point3d_id = Some(*id);
            }
        }
        if let Some(point) = model.points.get_mut(id) {
            point.xyz = xyz;
            point.track = track;
        }
    }
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
