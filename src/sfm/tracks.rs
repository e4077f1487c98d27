//! Feature tracks from pairwise inlier matches (SPEC §2.3): union–find over matched features,
//! tracks in which one image holds two features far apart are dropped, tracks of 3..100 views kept.

use std::collections::{BTreeMap, HashMap};

use nalgebra::Vector2;
use petgraph::unionfind::UnionFind;

/// A feature: (image index, keypoint index in that image).
pub type Feature = (usize, u32);

#[derive(Clone, Debug)]
pub struct TrackOptions {
    /// Two features of one image in one track farther apart than this (pixels) make the track
    /// inconsistent, and it is dropped; closer ones are merged into the first (GLOMAP: 10 px).
    pub max_same_image_distance_px: f64,
    /// Views a kept track must have (GLOMAP: 3 and 100; two-view tracks are too weak to position).
    pub min_views: usize,
    pub max_views: usize,
}

impl Default for TrackOptions {
    fn default() -> Self {
        TrackOptions {
            max_same_image_distance_px: 10.0,
            min_views: 3,
            max_views: 100,
        }
    }
}

/// Counts of what [`build_tracks`] kept and why it dropped the rest.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TrackStats {
    pub candidate_tracks: usize,
    pub inconsistent: usize,
    pub too_short: usize,
    pub too_long: usize,
    pub kept: usize,
}

/// Tracks (each sorted by image, one feature per image) from matches between features.
/// `keypoint(feature)` gives a feature's pixel position for the consistency check; `None` counts
/// as a match to a missing keypoint, which makes the track inconsistent.
pub fn build_tracks(
    matches: impl IntoIterator<Item = (Feature, Feature)>,
    keypoint: impl Fn(Feature) -> Option<Vector2<f64>>,
    options: &TrackOptions,
) -> (Vec<Vec<Feature>>, TrackStats) {
    let mut node_of: HashMap<Feature, usize> = HashMap::new();
    let mut features: Vec<Feature> = Vec::new();
    let mut edges = Vec::new();
    let mut node = |f: Feature| {
        *node_of.entry(f).or_insert_with(|| {
            features.push(f);
            features.len() - 1
        })
    };
    for (a, b) in matches {
        edges.push((node(a), node(b)));
    }
    let mut sets = UnionFind::<usize>::new(features.len());
    for (a, b) in edges {
        sets.union(a, b);
    }
    let mut groups: BTreeMap<usize, Vec<Feature>> = BTreeMap::new();
    for (n, &f) in features.iter().enumerate() {
        groups.entry(sets.find(n)).or_default().push(f);
    }

    let mut stats = TrackStats {
        candidate_tracks: groups.len(),
        ..Default::default()
    };
    let limit2 = options.max_same_image_distance_px.powi(2);
    let mut tracks = Vec::new();
    'groups: for (_, mut group) in groups {
        group.sort_unstable();
        let mut track: Vec<Feature> = Vec::with_capacity(group.len());
        for image_features in group.chunk_by(|a, b| a.0 == b.0) {
            let positions: Option<Vec<Vector2<f64>>> =
                image_features.iter().map(|&f| keypoint(f)).collect();
            let Some(positions) = positions else {
                stats.inconsistent += 1;
                continue 'groups;
            };
            let spread_ok = positions.iter().enumerate().all(|(i, p)| {
                positions[i + 1..]
                    .iter()
                    .all(|q| (p - q).norm_squared() <= limit2)
            });
            if !spread_ok {
                stats.inconsistent += 1;
                continue 'groups;
            }
            track.push(image_features[0]);
        }
        if track.len() < options.min_views {
            stats.too_short += 1;
        } else if track.len() > options.max_views {
            stats.too_long += 1;
        } else {
            tracks.push(track);
        }
    }
    stats.kept = tracks.len();
    (tracks, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> Option<Vector2<f64>> {
        Some(Vector2::new(x, 0.0))
    }

    #[test]
    fn chains_matches_into_tracks_and_filters_them() {
        // Track A: images 0-1-2-3 via a chain. Track B: two views only. Track C: image 5 holds two
        // features 50 px apart. Track D: image 7 holds two features 2 px apart (merged).
        let matches = vec![
            ((0, 1), (1, 1)),
            ((1, 1), (2, 1)),
            ((2, 1), (3, 1)),
            ((0, 2), (1, 2)),
            ((4, 3), (5, 3)),
            ((5, 3), (6, 3)),
            ((6, 3), (5, 4)),
            ((7, 5), (8, 5)),
            ((8, 5), (9, 5)),
            ((9, 5), (7, 6)),
        ];
        let keypoint = |(_, k): Feature| match k {
            4 => at(50.0),
            6 => at(2.0),
            _ => at(0.0),
        };
        let (tracks, stats) = build_tracks(matches, keypoint, &TrackOptions::default());
        assert_eq!(
            tracks,
            vec![
                vec![(0, 1), (1, 1), (2, 1), (3, 1)],
                vec![(7, 5), (8, 5), (9, 5)]
            ]
        );
        assert_eq!(
            stats,
            TrackStats {
                candidate_tracks: 4,
                inconsistent: 1,
                too_short: 1,
                too_long: 0,
                kept: 2
            }
        );
    }

    #[test]
    fn overlong_tracks_and_missing_keypoints_are_dropped() {
        let matches: Vec<_> = (0..5).map(|i| ((i, 0), (i + 1, 0))).collect();
        let options = TrackOptions {
            max_views: 4,
            ..Default::default()
        };
        let (tracks, stats) = build_tracks(matches.clone(), |_| at(0.0), &options);
        assert!(tracks.is_empty() && stats.too_long == 1);
        let (tracks, stats) = build_tracks(
            matches.into_iter().chain([((0, 0), (0, 9))]),
            |(_, k)| (k != 9).then(Vector2::zeros),
            &TrackOptions::default(),
        );
        assert!(tracks.is_empty() && stats.inconsistent == 1);
    }
}
