//! The incremental start the mapper falls back to when the global stages hold too little of the
//! capture (COLMAP's incremental mapper, in the pieces this crate already has): one well
//! triangulating image pair seeds the model, and every other image joins by absolute pose
//! ([`super::registration`]), with bundle adjustment whenever the model has grown by a fraction.
//!
//! Why: the global stages trust each pair's relative rotation, and an object turned in front of
//! the camera (or photographed from one side) gives pairs whose five-point rotation is wrong in
//! the majority — nearly planar faces, short baselines, the bas-relief ambiguity between a small
//! rotation and a sideways shift. On ethiopian-head (33 photos around a museum head) most
//! relative rotations were the identity where COLMAP's model turns 10–80°, and rotation averaging
//! kept a consistent core of 11 images. Absolute pose against triangulated points needs no
//! relative rotation; that is why COLMAP maps such sets.

use nalgebra::{Isometry3, Point3};

use crate::geometry::triangulation::triangulate_two_view;

use super::filtering::Reconstruction;
use super::relative_pose::RelativePose;
use super::view_graph::ViewGraphInput;

/// Options of the incremental fallback.
#[derive(Clone, Debug, PartialEq)]
pub struct IncrementalOptions {
    /// Try it at all; default true.
    pub enabled: bool,
    /// Run it and keep its model whatever the global stages gave; default false.
    pub always: bool,
    /// It is tried when rotation averaging kept fewer than this fraction of the matched images
    /// (or global positioning did not converge). *Chosen*: 0.75.
    pub min_global_fraction: f64,
    /// The seed pair's median triangulation angle must reach this, degrees; among such pairs the
    /// one with the most inliers seeds. COLMAP `init_min_tri_angle`: 16°; *chosen*: 8°, since
    /// object-centric sets of 30 photos around the object have few pairs that far apart with
    /// enough matches.
    pub min_seed_angle_deg: f64,
    /// A bundle adjustment runs once the registered images have grown by this fraction (at least
    /// one image). COLMAP `ba_global_images_ratio`: 1.1, i.e. 0.1.
    pub growth_per_bundle_adjustment: f64,
}

impl Default for IncrementalOptions {
    fn default() -> Self {
        IncrementalOptions {
            enabled: true,
            always: false,
            min_global_fraction: 0.75,
            min_seed_angle_deg: 8.0,
            growth_per_bundle_adjustment: 0.1,
        }
    }
}

/// Median angle (degrees) between the two rays of the pair's inliers that triangulate in front
/// of both cameras, and how many do.
fn median_triangulation_angle(input: &ViewGraphInput, pair: &RelativePose) -> (f64, usize) {
    let camera_i = &input.cameras[input.image_camera[pair.i]];
    let camera_j = &input.cameras[input.image_camera[pair.j]];
    let centre_j = pair
        .cam_j_from_cam_i
        .inverse_transform_point(&Point3::origin());
    let mut angles = Vec::with_capacity(pair.inlier_matches.len());
    for &(a, b) in &pair.inlier_matches {
        let (Some(&pa), Some(&pb)) = (
            input.keypoints[pair.i].get(a as usize),
            input.keypoints[pair.j].get(b as usize),
        ) else {
            continue;
        };
        let (x1, x2) = (
            camera_i.image_to_normalized(pa),
            camera_j.image_to_normalized(pb),
        );
        let Some(point) = triangulate_two_view(&pair.cam_j_from_cam_i, &x1, &x2) else {
            continue;
        };
        if point.z <= 0.0 || (pair.cam_j_from_cam_i * point).z <= 0.0 {
            continue;
        }
        let (ray_i, ray_j) = (point.coords, point - centre_j);
        angles.push(ray_i.angle(&ray_j).to_degrees());
    }
    if angles.is_empty() {
        return (0.0, 0);
    }
    angles.sort_by(f64::total_cmp);
    (angles[angles.len() / 2], angles.len())
}

/// The two-image reconstruction of the best seed pair (see [`IncrementalOptions`]): poses
/// identity and the pair's relative pose, one two-view track per inlier, no points yet (the
/// caller triangulates). `None` without any pair.
pub fn seed_reconstruction(
    input: &ViewGraphInput,
    relative_poses: &[RelativePose],
    options: &IncrementalOptions,
) -> Option<Reconstruction> {
    // Planar or panoramic pairs decompose ambiguously: seed from them only when nothing else is.
    let scored = relative_poses.iter().map(|pair| {
        let (angle, count) = median_triangulation_angle(input, pair);
        let wide = angle >= options.min_seed_angle_deg;
        (
            !pair.ambiguous,
            wide,
            count as f64 * angle.min(options.min_seed_angle_deg),
            pair,
        )
    });
    let (_, _, _, seed) = scored.max_by(|a, b| {
        (a.0, a.1)
            .cmp(&(b.0, b.1))
            .then(a.2.total_cmp(&b.2))
            .then((b.3.i, b.3.j).cmp(&(a.3.i, a.3.j)))
    })?;
    let images = vec![seed.i, seed.j];
    Some(Reconstruction {
        registered: vec![true; 2],
        cams_from_world: vec![Isometry3::identity(), seed.cam_j_from_cam_i],
        cameras: input.cameras.clone(),
        image_camera: images.iter().map(|&i| input.image_camera[i]).collect(),
        keypoints: images.iter().map(|&i| input.keypoints[i].clone()).collect(),
        images,
        tracks: seed
            .inlier_matches
            .iter()
            .map(|&(a, b)| vec![(0, a), (1, b)])
            .collect(),
        points: vec![None; seed.inlier_matches.len()],
        camera_spreads: Vec::new(),
    })
}
