//! Images the global stages left out, added by absolute pose against the model's points (the
//! step of COLMAP's incremental mapper, `RegisterNextImage`, and of GLOMAP's advice to finish a
//! global model with `image_registrator`): P3P in MSAC on the 2D–3D correspondences that the
//! image's verified matches give, then its tracks are extended and new ones triangulated, and a
//! bundle adjustment follows each pass. Passes repeat while images are added.
//!
//! Why: rotation averaging drops images whose relative poses disagree with the rest (short
//! baselines, planar pairs, a wrong focal), and the view graph's largest component loses the
//! images that only weak pairs join. Their matches to registered images still see the model's
//! points, and absolute pose needs no relative pose at all: it is how COLMAP registers every
//! image of the object-centric sets where the global stages lost up to half of them.

use std::collections::HashMap;

use serde::Serialize;

use crate::bridge::solver::SolverError;
use crate::geometry::absolute_pose::{estimate_absolute_pose, AbsolutePoseOptions};

use super::filtering::Reconstruction;
use super::mapper::SfmOptions;
use super::view_graph::ViewGraphInput;

/// Options of [`register_remaining_images`].
#[derive(Clone, Debug)]
pub struct RegistrationOptions {
    /// Run the step; default true.
    pub enabled: bool,
    /// P3P MSAC and its gates (COLMAP's mapper: 12 px, ≥ 30 inliers, ratio ≥ 0.25).
    pub absolute_pose: AbsolutePoseOptions,
    /// Passes over the remaining images, each ended by a bundle adjustment. *Chosen*: 10 (an
    /// image registered in one pass adds points that let its neighbours register in the next;
    /// each pass costs one BA).
    pub max_passes: usize,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        RegistrationOptions {
            enabled: true,
            absolute_pose: AbsolutePoseOptions::default(),
            max_passes: 10,
        }
    }
}

/// What [`register_remaining_images`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RegistrationStats {
    /// Images that were not registered when the step started and had matches.
    pub candidates: usize,
    /// Images registered by absolute pose.
    pub registered: usize,
    /// Absolute-pose estimations tried (an image may be tried in several passes).
    pub attempts: usize,
    pub passes: usize,
    /// Two-view tracks started from verified matches that no track held (the registered
    /// images' unused matches, then each new image's).
    pub new_tracks: usize,
}

/// A matched image of one image: its input index, the pair's matches, and whether they are
/// stored (other's keypoint, own keypoint).
type Neighbour<'a> = (usize, &'a [(u32, u32)], bool);

/// Per image of the input: the images it is matched with.
fn adjacency(input: &ViewGraphInput) -> Vec<Vec<Neighbour<'_>>> {
    let mut adjacent = vec![Vec::new(); input.images.len()];
    for pair in &input.pairs {
        adjacent[pair.i].push((pair.j, pair.matches.as_slice(), false));
        adjacent[pair.j].push((pair.i, pair.matches.as_slice(), true));
    }
    adjacent
}

/// Inserts `feature` into `track`, which stays sorted by image.
fn insert_sorted(track: &mut Vec<(usize, u32)>, feature: (usize, u32)) {
    let at = track.partition_point(|f| f.0 < feature.0);
    track.insert(at, feature);
}

/// Links image `slot`'s matches with registered images (`adjacent`, oriented from `slot`) into
/// tracks: a match whose other feature is in a track without a point extends that track, one
/// whose features are in no track starts a two-view track. Returns the tracks started.
fn link_matches(
    reconstruction: &mut Reconstruction,
    adjacent: &[Neighbour],
    slot: usize,
    slot_of: &HashMap<usize, usize>,
    feature_track: &mut HashMap<(usize, u32), usize>,
) -> usize {
    let mut started = 0;
    for &(other, matches, flipped) in adjacent {
        let Some(&o) = slot_of.get(&other) else {
            continue;
        };
        if !reconstruction.registered[o] || o == slot {
            continue;
        }
        for &(a, b) in matches {
            let (mine, theirs) = if flipped { (b, a) } else { (a, b) };
            if feature_track.contains_key(&(slot, mine)) {
                continue;
            }
            match feature_track.get(&(o, theirs)).copied() {
                Some(t) => {
                    if reconstruction.points[t].is_none()
                        && !reconstruction.tracks[t].iter().any(|f| f.0 == slot)
                    {
                        insert_sorted(&mut reconstruction.tracks[t], (slot, mine));
                        feature_track.insert((slot, mine), t);
                    }
                }
                None => {
                    let t = reconstruction.tracks.len();
                    let mut track = vec![(o, theirs)];
                    insert_sorted(&mut track, (slot, mine));
                    reconstruction.tracks.push(track);
                    reconstruction.points.push(None);
                    feature_track.insert((o, theirs), t);
                    feature_track.insert((slot, mine), t);
                    started += 1;
                }
            }
        }
    }
    started
}

/// [`link_matches`] for every registered image: the verified matches that the global stages
/// did not use (pairs rotation averaging dropped, two-view tracks) become tracks, so that the
/// images left out find more of the model's points. Returns the tracks started.
fn link_registered_matches(
    reconstruction: &mut Reconstruction,
    adjacent: &[Vec<Neighbour>],
    slot_of: &HashMap<usize, usize>,
    feature_track: &mut HashMap<(usize, u32), usize>,
) -> usize {
    let mut started = 0;
    for slot in 0..reconstruction.images.len() {
        if reconstruction.registered[slot] {
            let i = reconstruction.images[slot];
            started += link_matches(reconstruction, &adjacent[i], slot, slot_of, feature_track);
        }
    }
    started
}

/// How many images a pass may add before its bundle adjustment, and how many passes there are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub max_passes: usize,
    /// A pass adds at most this fraction of the registered images (at least one); `None`: all
    /// it can.
    pub growth: Option<f64>,
}

/// Registers the input images that `reconstruction` lacks (or dropped) by absolute pose, in
/// passes; `adjust` runs after each pass that added an image (bundle adjustment and filtering).
pub fn register_remaining_images(
    reconstruction: &mut Reconstruction,
    input: &ViewGraphInput,
    options: &SfmOptions,
    schedule: Schedule,
    mut adjust: impl FnMut(&mut Reconstruction) -> Result<(), SolverError>,
) -> Result<RegistrationStats, SolverError> {
    let registration = &options.registration;
    let mut stats = RegistrationStats::default();
    if !registration.enabled {
        return Ok(stats);
    }
    let adjacent = adjacency(input);
    let mut slot_of: HashMap<usize, usize> = reconstruction
        .images
        .iter()
        .enumerate()
        .map(|(slot, &i)| (i, slot))
        .collect();
    let is_registered = |r: &Reconstruction, slot_of: &HashMap<usize, usize>, i: usize| {
        slot_of.get(&i).is_some_and(|&s| r.registered[s])
    };
    let mut candidates: Vec<usize> = (0..input.images.len())
        .filter(|&i| !adjacent[i].is_empty() && !is_registered(reconstruction, &slot_of, i))
        .collect();
    stats.candidates = candidates.len();
    let mut feature_track: HashMap<(usize, u32), usize> = HashMap::new();
    for (t, track) in reconstruction.tracks.iter().enumerate() {
        for &f in track {
            feature_track.insert(f, t);
        }
    }

    if !candidates.is_empty() {
        stats.new_tracks +=
            link_registered_matches(reconstruction, &adjacent, &slot_of, &mut feature_track);
        reconstruction.retriangulate(options);
    }

    while stats.passes < schedule.max_passes && !candidates.is_empty() {
        stats.passes += 1;
        // Per candidate, its (keypoint, track with a point) correspondences, most first: the
        // image that sees the most of the model is the safest to add (COLMAP's order).
        let mut ranked: Vec<(usize, Vec<(u32, usize)>)> = candidates
            .iter()
            .map(|&i| {
                let mut found: Vec<(u32, usize)> = Vec::new();
                for &(other, matches, flipped) in &adjacent[i] {
                    let Some(&o) = slot_of.get(&other) else {
                        continue;
                    };
                    if !reconstruction.registered[o] {
                        continue;
                    }
                    for &(a, b) in matches {
                        let (mine, theirs) = if flipped { (b, a) } else { (a, b) };
                        if let Some(&t) = feature_track.get(&(o, theirs)) {
                            if reconstruction.points[t].is_some() {
                                found.push((mine, t));
                            }
                        }
                    }
                }
                found.sort_unstable();
                found.dedup();
                (i, found)
            })
            .filter(|(_, found)| found.len() >= registration.absolute_pose.min_inliers)
            .collect();
        ranked.sort_by_key(|(i, found)| (std::cmp::Reverse(found.len()), *i));

        let registered_now = reconstruction.registered.iter().filter(|&&r| r).count();
        let limit = schedule.growth.map_or(usize::MAX, |g| {
            ((g * registered_now as f64).ceil() as usize).max(1)
        });
        let mut added = 0;
        for (i, found) in ranked {
            if added >= limit {
                break;
            }
            stats.attempts += 1;
            let camera = &reconstruction.cameras[input.image_camera[i]];
            let keypoints = &input.keypoints[i];
            // Only correspondences with a keypoint and a point, so that the pose's inlier flags
            // line up with `found`.
            let (mut kept, mut pixels, mut points) = (Vec::new(), Vec::new(), Vec::new());
            for &(k, t) in &found {
                if let (Some(&pixel), Some(point)) =
                    (keypoints.get(k as usize), reconstruction.points[t].as_ref())
                {
                    kept.push((k, t));
                    pixels.push(pixel);
                    points.push(point.xyz);
                }
            }
            let found = kept;
            let Some(pose) =
                estimate_absolute_pose(camera, &pixels, &points, &registration.absolute_pose)
            else {
                continue;
            };
            let slot = match slot_of.get(&i) {
                Some(&slot) => {
                    reconstruction.registered[slot] = true;
                    reconstruction.cams_from_world[slot] = pose.cam_from_world;
                    slot
                }
                None => {
                    let slot = reconstruction.images.len();
                    reconstruction.images.push(i);
                    reconstruction.registered.push(true);
                    reconstruction.cams_from_world.push(pose.cam_from_world);
                    reconstruction.image_camera.push(input.image_camera[i]);
                    reconstruction.keypoints.push(keypoints.clone());
                    slot_of.insert(i, slot);
                    slot
                }
            };
            // The inliers observe their points; a keypoint or a point takes one pairing only.
            let mut used_tracks = std::collections::HashSet::new();
            for (&(k, t), inlier) in found.iter().zip(&pose.inliers) {
                if !inlier || !used_tracks.insert(t) {
                    continue;
                }
                match feature_track.get(&(slot, k)) {
                    // An image dropped earlier is still in its tracks: it observes them again.
                    Some(&own) if own == t => {}
                    Some(_) => continue,
                    None if reconstruction.tracks[t].iter().any(|f| f.0 == slot) => continue,
                    None => {
                        insert_sorted(&mut reconstruction.tracks[t], (slot, k));
                        feature_track.insert((slot, k), t);
                    }
                }
                if let Some(point) = &mut reconstruction.points[t] {
                    if !point.observations.iter().any(|f| f.0 == slot) {
                        point.observations.push((slot, k));
                    }
                }
            }
            // Its other matches to registered images extend pointless tracks or start new ones,
            // which retriangulation then turns into points.
            stats.new_tracks += link_matches(
                reconstruction,
                &adjacent[i],
                slot,
                &slot_of,
                &mut feature_track,
            );
            added += 1;
            // Later candidates of this pass see the points this image adds.
            reconstruction.retriangulate(options);
        }
        if added == 0 {
            break;
        }
        stats.registered += added;
        adjust(reconstruction)?;
        candidates.retain(|&i| !is_registered(reconstruction, &slot_of, i));
    }
    Ok(stats)
}
