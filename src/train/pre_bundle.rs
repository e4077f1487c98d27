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

use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use crate::bridge::bundle_adjustment::{bundle_adjust, BundleAdjustmentOptions, Observation};
use crate::bridge::solver::{Loss, SolverError};
use crate::camera::Camera;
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
    let mut problem = Problem::new(model)?;
    let huber = BundleAdjustmentOptions {
        refine_focal: false,
        refine_extra: false,
        ..Default::default()
    };
    let first = BundleAdjustmentOptions {
        loss: options.first_round_loss,
        ..huber.clone()
    };
    for round in 0..options.rounds {
        let ba_options = if round == 0 { &first } else { &huber };
        let Some(done) = problem.round(ba_options, options.max_reprojection_error_px)? else {
            break;
        };
        let dropped = done.dropped;
        report.rounds.push(done);
        // A round that dropped nothing changes nothing for the next, unless the loss changes.
        if dropped == 0 && round > 0 {
            break;
        }
    }
    let Problem {
        poses,
        points,
        tracks,
        ..
    } = problem;
    report.points_removed = write_back(model, &poses, points, tracks);
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// The model in the solver's layout (cameras, poses, points and tracks by slot), borrowing the
/// model for its keypoints.
struct Problem<'m> {
    model: &'m SparseModel,
    image_slot: BTreeMap<ImageId, usize>,
    cameras: Vec<Camera>,
    image_camera: Vec<usize>,
    poses: Vec<Isometry3<f64>>,
    points: Vec<Vector3<f64>>,
    /// Point `p`'s remaining observations; points with fewer than two are out of the problem.
    tracks: Vec<Vec<(ImageId, u32)>>,
}

impl<'m> Problem<'m> {
    /// Checks every camera, image and keypoint reference before anything is solved.
    fn new(model: &'m SparseModel) -> Result<Self, PreBundleError> {
        let camera_slot: BTreeMap<_, _> = model
            .cameras
            .keys()
            .enumerate()
            .map(|(i, id)| (*id, i))
            .collect();
        let cameras: Vec<_> = model.cameras.values().cloned().collect();
        let image_slot: BTreeMap<_, _> = model
            .images
            .keys()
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
        check_tracks(model)?;
        Ok(Self {
            model,
            image_slot,
            cameras,
            image_camera,
            poses: model.images.values().map(|i| i.cam_from_world).collect(),
            points: model.points.values().map(|p| p.xyz).collect(),
            tracks: model.points.values().map(|p| p.track.clone()).collect(),
        })
    }

    fn pixel(&self, image: ImageId, index: u32) -> Vector2<f64> {
        self.model.images[&image].points2d[index as usize].xy
    }

    /// One solve and filter; `None` when no observations are left to solve.
    fn round(
        &mut self,
        ba_options: &BundleAdjustmentOptions,
        max_error_px: f64,
    ) -> Result<Option<PreBundleRound>, PreBundleError> {
        let observations = self.observations();
        if observations.is_empty() {
            return Ok(None);
        }
        let summary = bundle_adjust(
            &mut self.cameras,
            &self.image_camera,
            &mut self.poses,
            &mut self.points,
            &observations,
            ba_options,
        )?;
        let (mut errors, dropped) = self.filter(observations.len(), max_error_px);
        errors.sort_by(f64::total_cmp);
        Ok(Some(PreBundleRound {
            iterations: summary.iterations,
            observations: observations.len(),
            median_error_px: errors.get(errors.len() / 2).copied().unwrap_or(0.0),
            dropped,
        }))
    }

    /// The observations of every point still observed twice.
    fn observations(&self) -> Vec<Observation> {
        self.tracks
            .iter()
            .enumerate()
            .filter(|(_, track)| track.len() >= 2)
            .flat_map(|(p, track)| {
                track.iter().map(move |&(image, index)| Observation {
                    image: self.image_slot[&image],
                    point: p,
                    pixel: self.pixel(image, index),
                })
            })
            .collect()
    }

    /// Drops the observations reprojecting beyond `max_error_px` from the solved points'
    /// tracks: the errors of all `count` observations (unsorted) and how many were dropped.
    fn filter(&mut self, count: usize, max_error_px: f64) -> (Vec<f64>, usize) {
        let mut errors = Vec::with_capacity(count);
        let mut dropped = 0;
        let mut tracks = std::mem::take(&mut self.tracks);
        for (p, track) in tracks.iter_mut().enumerate() {
            if track.len() < 2 {
                continue;
            }
            track.retain(|&(image, index)| {
                let slot = self.image_slot[&image];
                let camera = &self.cameras[self.image_camera[slot]];
                let error = camera
                    .project((self.poses[slot] * Point3::from(self.points[p])).coords)
                    .map_or(f64::INFINITY, |x| (x - self.pixel(image, index)).norm());
                errors.push(error);
                let keep = error <= max_error_px;
                dropped += usize::from(!keep);
                keep
            });
        }
        self.tracks = tracks;
        (errors, dropped)
    }
}

/// Every track names an image the model holds and one of its keypoints.
fn check_tracks(model: &SparseModel) -> Result<(), PreBundleError> {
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
    Ok(())
}

/// Writes the solved poses and points and the filtered tracks into `model` (in the order
/// [`Problem::new`] read them), relinking the keypoints; returns how many points were removed.
fn write_back(
    model: &mut SparseModel,
    poses: &[Isometry3<f64>],
    points: Vec<Vector3<f64>>,
    tracks: Vec<Vec<(ImageId, u32)>>,
) -> usize {
    let point_ids: Vec<Point3DId> = model.points.keys().copied().collect();
    for (image, pose) in model.images.values_mut().zip(poses) {
        image.cam_from_world = *pose;
    }
    for image in model.images.values_mut() {
        for keypoint in &mut image.points2d {
            keypoint.point3d_id = None;
        }
    }
    let mut removed = 0;
    for ((id, track), xyz) in point_ids.iter().zip(tracks).zip(points) {
        if track.len() < 2 {
            model.points.remove(id);
            removed += 1;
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
    removed
}
