//! The reconstruction between bundle adjustments, and what is done to it there: BA over the
//! registered images, filtering of observations and points (reprojection error, triangulation
//! angle), retriangulation of tracks that lost their point (SPEC §2.5).

use nalgebra::{Isometry3, Point3, Vector2, Vector3};
use serde::Serialize;

use crate::bridge::bundle_adjustment::{bundle_adjust, BundleAdjustmentOptions, Observation};
use crate::bridge::solver::{SolverError, SolverSummary};
use crate::camera::Camera;
use crate::geometry::triangulation::{max_triangulation_angle_deg, triangulate};
use crate::geometry::{centre, pose_from_rotation_centre, rms_spread};

use super::mapper::SfmOptions;
use super::sanity::{normalization, SanityOptions};

/// A track's 3D point and the track features that observe it: (image, keypoint index).
#[derive(Clone, Debug)]
pub struct TrackPoint {
    pub xyz: Vector3<f64>,
    pub observations: Vec<(usize, u32)>,
}

/// Images are indexed `0..images.len()` (the images that rotation averaging registered).
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// Per image: its index in the database input.
    pub images: Vec<usize>,
    /// Per image: still registered (an image left with too few points drops out).
    pub registered: Vec<bool>,
    pub cams_from_world: Vec<Isometry3<f64>>,
    /// All database cameras (refined in place by BA where used).
    pub cameras: Vec<Camera>,
    /// Per image: index into `cameras`.
    pub image_camera: Vec<usize>,
    /// Per image: keypoint pixels.
    pub keypoints: Vec<Vec<Vector2<f64>>>,
    /// Every track, features (image, keypoint index) sorted by image.
    pub tracks: Vec<Vec<(usize, u32)>>,
    /// Per track: its point, if it has one.
    pub points: Vec<Option<TrackPoint>>,
    /// RMS spread of the registered camera centres before and after each bundle adjustment
    /// (equal: the gauge holds the scale, see [`crate::bridge::bundle_adjustment::Gauge`]).
    pub camera_spreads: Vec<[f64; 2]>,
}

/// What one filtering pass removed.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FilterCounts {
    /// Observations above the reprojection-error threshold (or behind the camera).
    pub observations_reprojection: usize,
    /// Points left with fewer than two observations.
    pub points_too_few_observations: usize,
    /// Points below the triangulation-angle threshold.
    pub points_small_angle: usize,
    /// Images deregistered before the next BA for too few observations.
    pub images_dropped: usize,
}

impl Reconstruction {
    /// Pixel distance between keypoint `k` of `image` and the projection of `xyz` (∞ behind).
    pub fn reprojection_error(&self, image: usize, k: u32, xyz: &Vector3<f64>) -> f64 {
        let camera = &self.cameras[self.image_camera[image]];
        let point_cam = self.cams_from_world[image] * Point3::from(*xyz);
        match (
            camera.project(point_cam.coords),
            self.keypoints[image].get(k as usize),
        ) {
            (Some(projected), Some(observed)) => (projected - observed).norm(),
            _ => f64::INFINITY,
        }
    }

    /// Centres of the registered images, world frame.
    pub fn registered_centres(&self) -> Vec<Point3<f64>> {
        (0..self.images.len())
            .filter(|&i| self.registered[i])
            .map(|i| centre(&self.cams_from_world[i]))
            .collect()
    }

    /// Moves the gauge as COLMAP's `Reconstruction::Normalize` does ([`normalization`]): the
    /// registered centres' percentile box centred at the origin with diagonal
    /// `options.extent`. Reprojection errors do not change. Returns false (and changes nothing)
    /// when the centres span no box.
    pub fn normalize(&mut self, options: &SanityOptions) -> bool {
        let Some((origin, scale)) = normalization(&self.registered_centres(), options) else {
            return false;
        };
        for pose in &mut self.cams_from_world {
            let c = centre(pose);
            *pose = pose_from_rotation_centre(pose.rotation, &Point3::from(scale * (c - origin)));
        }
        for point in self.points.iter_mut().flatten() {
            point.xyz = scale * (point.xyz - origin);
        }
        true
    }

    /// Observations of all points.
    pub fn num_observations(&self) -> usize {
        self.points
            .iter()
            .flatten()
            .map(|p| p.observations.len())
            .sum()
    }

    fn observation_counts(&self) -> Vec<usize> {
        let mut counts = vec![0; self.images.len()];
        for point in self.points.iter().flatten() {
            for &(image, _) in &point.observations {
                counts[image] += 1;
            }
        }
        counts
    }

    /// Deregisters images observing fewer than `min_observations` points; returns how many.
    pub fn drop_weak_images(&mut self, min_observations: usize) -> usize {
        let counts = self.observation_counts();
        let mut dropped = 0;
        for (registered, count) in self.registered.iter_mut().zip(counts) {
            if *registered && count < min_observations {
                *registered = false;
                dropped += 1;
            }
        }
        if dropped > 0 {
            let registered = self.registered.clone();
            for slot in &mut self.points {
                if let Some(point) = slot {
                    point.observations.retain(|(image, _)| registered[*image]);
                    if point.observations.len() < 2 {
                        *slot = None;
                    }
                }
            }
        }
        dropped
    }

    /// One BA over the registered images, the cameras they use and the points with at least
    /// `min_track_length` (and ≥ 2) observations; shorter points keep their position. The first
    /// registered image holds the gauge.
    pub fn bundle_adjust(
        &mut self,
        options: &BundleAdjustmentOptions,
        min_observations_per_image: usize,
        min_track_length: usize,
    ) -> Result<Option<SolverSummary>, SolverError> {
        self.drop_weak_images(min_observations_per_image);
        let images: Vec<usize> = (0..self.images.len())
            .filter(|&i| self.registered[i])
            .collect();
        if images.len() < 2 {
            return Ok(None);
        }
        let mut image_slot = vec![usize::MAX; self.images.len()];
        for (slot, &i) in images.iter().enumerate() {
            image_slot[i] = slot;
        }
        let mut camera_slot = vec![usize::MAX; self.cameras.len()];
        let mut cameras = Vec::new();
        let mut image_camera = Vec::with_capacity(images.len());
        for &i in &images {
            let c = self.image_camera[i];
            if camera_slot[c] == usize::MAX {
                camera_slot[c] = cameras.len();
                cameras.push(self.cameras[c].clone());
            }
            image_camera.push(camera_slot[c]);
        }
        let mut cams_from_world: Vec<_> = images.iter().map(|&i| self.cams_from_world[i]).collect();
        let mut point_tracks = Vec::new();
        let mut points_world = Vec::new();
        let mut observations = Vec::new();
        for (t, slot) in self.points.iter().enumerate() {
            let Some(point) = slot else { continue };
            if point.observations.len() < min_track_length {
                continue;
            }
            let index = points_world.len();
            let mut added = 0;
            for &(image, k) in &point.observations {
                if let Some(&pixel) = self.keypoints[image].get(k as usize) {
                    observations.push(Observation {
                        image: image_slot[image],
                        point: index,
                        pixel,
                    });
                    added += 1;
                }
            }
            if added < 2 {
                observations.truncate(observations.len() - added);
                continue;
            }
            point_tracks.push(t);
            points_world.push(point.xyz);
        }
        if points_world.is_empty() {
            return Ok(None);
        }
        let spread_before = rms_spread(&self.registered_centres());
        let summary = bundle_adjust(
            &mut cameras,
            &image_camera,
            &mut cams_from_world,
            &mut points_world,
            &observations,
            options,
        )?;
        if !summary.usable {
            return Ok(Some(summary));
        }
        for (slot, &i) in images.iter().enumerate() {
            self.cams_from_world[i] = cams_from_world[slot];
        }
        for (c, slot) in camera_slot.iter().enumerate() {
            if *slot != usize::MAX {
                self.cameras[c] = cameras[*slot].clone();
            }
        }
        for (&t, xyz) in point_tracks.iter().zip(points_world) {
            if let Some(point) = &mut self.points[t] {
                point.xyz = xyz;
            }
        }
        self.camera_spreads
            .push([spread_before, rms_spread(&self.registered_centres())]);
        Ok(Some(summary))
    }

    fn max_angle_deg(&self, point: &TrackPoint) -> f64 {
        let poses: Vec<_> = point
            .observations
            .iter()
            .map(|&(image, _)| self.cams_from_world[image])
            .collect();
        max_triangulation_angle_deg(&poses, &Point3::from(point.xyz))
    }

    /// Drops the points whose largest ray angle is below `min_angle_deg`; returns how many.
    pub fn drop_small_angle_points(&mut self, min_angle_deg: f64) -> usize {
        let mut dropped = 0;
        for t in 0..self.points.len() {
            let small = self.points[t]
                .as_ref()
                .is_some_and(|p| self.max_angle_deg(p) < min_angle_deg);
            if small {
                self.points[t] = None;
                dropped += 1;
            }
        }
        dropped
    }

    /// Drops observations above the reprojection threshold, then points with fewer than two
    /// observations or a triangulation angle below the threshold.
    pub fn filter(&mut self, options: &SfmOptions) -> FilterCounts {
        let mut counts = FilterCounts::default();
        for t in 0..self.points.len() {
            let Some(mut point) = self.points[t].take() else {
                continue;
            };
            let before = point.observations.len();
            point.observations.retain(|&(image, k)| {
                self.registered[image]
                    && self.reprojection_error(image, k, &point.xyz)
                        <= options.max_reprojection_error_px
            });
            counts.observations_reprojection += before - point.observations.len();
            if point.observations.len() < 2 {
                counts.points_too_few_observations += 1;
                continue;
            }
            if self.max_angle_deg(&point) < options.min_triangulation_angle_deg {
                counts.points_small_angle += 1;
                continue;
            }
            self.points[t] = Some(point);
        }
        counts.images_dropped = self.drop_weak_images(options.min_observations_per_image);
        counts
    }

    /// Triangulates (DLT with the current poses) every track without a point, keeping the
    /// features that reproject within the threshold; returns how many points came back.
    pub fn retriangulate(&mut self, options: &SfmOptions) -> usize {
        let mut restored = 0;
        for t in 0..self.tracks.len() {
            if self.points[t].is_some() {
                continue;
            }
            let features: Vec<(usize, u32)> = self.tracks[t]
                .iter()
                .filter(|(image, _)| self.registered[*image])
                .copied()
                .collect();
            if features.len() < 2 {
                continue;
            }
            let mut poses = Vec::with_capacity(features.len());
            let mut normalized = Vec::with_capacity(features.len());
            for &(image, k) in &features {
                let Some(&pixel) = self.keypoints[image].get(k as usize) else {
                    continue;
                };
                poses.push(self.cams_from_world[image]);
                normalized.push(self.cameras[self.image_camera[image]].image_to_normalized(pixel));
            }
            let Some(xyz) = triangulate(&poses, &normalized) else {
                continue;
            };
            let observations: Vec<(usize, u32)> = features
                .into_iter()
                .filter(|&(image, k)| {
                    self.reprojection_error(image, k, &xyz.coords)
                        <= options.max_reprojection_error_px
                })
                .collect();
            if observations.len() < 2 {
                continue;
            }
            let point = TrackPoint {
                xyz: xyz.coords,
                observations,
            };
            if self.max_angle_deg(&point) >= options.min_triangulation_angle_deg {
                self.points[t] = Some(point);
                restored += 1;
            }
        }
        restored
    }
}
