//! The mapper's input, loaded from a COLMAP database: cameras, images, keypoints, and the image
//! pairs whose matches seed relative-pose estimation (SPEC §1, §2.1).
//!
//! The pairs come from `two_view_geometries`: COLMAP's verified inliers of every pair whose
//! configuration describes a usable two-view geometry. A database that was only matched (no
//! geometric verification) falls back to the raw `matches`, with a warning: our own MSAC then
//! does all of the outlier rejection.

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Matrix3, Vector2};

use crate::camera::Camera;
use crate::ids::{CameraId, ImageId};
use crate::io::colmap_db::{ColmapDatabase, DbError, DbImage, TwoViewConfig};

use super::relative_pose::ImagePair;

/// Two-view configurations whose inliers seed the view graph: every configuration with a
/// geometry, i.e. not UNDEFINED, DEGENERATE or MULTIPLE. GLOMAP also leaves WATERMARK out;
/// *chosen*: in, as COLMAP's mapper reads it (`Mapper.ignore_watermarks` defaults to false).
/// COLMAP calls a pair WATERMARK when its inliers fit a pure image translation in the border
/// region, which is also what a camera orbiting an object in front of a plain background gives:
/// ethiopian-head has 354 such pairs of 528, real motion (median shifts of 10–135 px along x),
/// and without them the mapper ended 14–20° from COLMAP's model.
pub const USABLE_CONFIGS: [TwoViewConfig; 6] = [
    TwoViewConfig::Calibrated,
    TwoViewConfig::Uncalibrated,
    TwoViewConfig::Planar,
    TwoViewConfig::Panoramic,
    TwoViewConfig::PlanarOrPanoramic,
    TwoViewConfig::Watermark,
];

/// Configurations whose essential-matrix pose is not to be trusted on its own: those in which a
/// homography explains the pair's inliers (COLMAP: the H inliers are more than
/// `max_H_inlier_ratio` = 0.8 of the E inliers), where the scene is planar or the motion a pure
/// rotation and the pose decomposed from E is ambiguous, and WATERMARK, whose inliers may be a
/// mark fixed in the image frame. On nerf-chair a PLANAR_OR_PANORAMIC pair with 41 inliers gave
/// a relative rotation 32° from the truth that fits its matches better (36 Sampson inliers at
/// 1 px) than the true pose (33).
pub const AMBIGUOUS_CONFIGS: [TwoViewConfig; 4] = [
    TwoViewConfig::Planar,
    TwoViewConfig::Panoramic,
    TwoViewConfig::PlanarOrPanoramic,
    TwoViewConfig::Watermark,
];

/// Per edge `(i, j)` of an undirected multigraph on `num_images` vertices: whether it is a bridge,
/// i.e. lies on no cycle, so that removing it disconnects its component. Rotation averaging can
/// only reject a wrong relative rotation that some cycle contradicts; a bridge is taken on trust.
/// Iterative Tarjan lowlink (no recursion: view graphs can be long chains).
pub fn bridges(num_images: usize, edges: &[(usize, usize)]) -> Vec<bool> {
    let mut adjacent: Vec<Vec<(usize, usize)>> = vec![Vec::new(); num_images];
    for (e, &(i, j)) in edges.iter().enumerate() {
        if i < num_images && j < num_images && i != j {
            adjacent[i].push((j, e));
            adjacent[j].push((i, e));
        }
    }
    let mut is_bridge = vec![false; edges.len()];
    let mut order = vec![usize::MAX; num_images];
    let mut low = vec![0usize; num_images];
    let mut counter = 0;
    for root in 0..num_images {
        if order[root] != usize::MAX {
            continue;
        }
        order[root] = counter;
        low[root] = counter;
        counter += 1;
        // (vertex, edge it was entered by, next adjacency index)
        let mut stack = vec![(root, usize::MAX, 0usize)];
        while let Some(top) = stack.last_mut() {
            let (v, parent_edge) = (top.0, top.1);
            if let Some(&(w, e)) = adjacent[v].get(top.2) {
                top.2 += 1;
                if e == parent_edge {
                    continue;
                }
                if order[w] == usize::MAX {
                    order[w] = counter;
                    low[w] = counter;
                    counter += 1;
                    stack.push((w, e, 0));
                } else {
                    low[v] = low[v].min(order[w]);
                }
            } else {
                stack.pop();
                if let Some(&(u, _, _)) = stack.last() {
                    low[u] = low[u].min(low[v]);
                    if low[v] > order[u] {
                        is_bridge[parent_edge] = true;
                    }
                }
            }
        }
    }
    is_bridge
}

/// Where the pairs' matches came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum PairSource {
    /// `two_view_geometries` inliers (COLMAP's geometric verification).
    TwoViewGeometries,
    /// Raw `matches`: the database has no two-view geometries.
    RawMatches,
}

/// Everything the mapper reads from a database, images indexed `0..images.len()` in id order.
#[derive(Clone, Debug)]
pub struct ViewGraphInput {
    /// The database's cameras, in id order.
    pub cameras: Vec<Camera>,
    /// Per camera: whether its focal length is a prior (EXIF) or COLMAP's 1.2·max(w, h) guess.
    pub prior_focal_length: Vec<bool>,
    pub images: Vec<DbImage>,
    /// Per image: index into `cameras`.
    pub image_camera: Vec<usize>,
    /// Per image: keypoint positions in pixels (empty if the image has none).
    pub keypoints: Vec<Vec<Vector2<f64>>>,
    /// Pairs with at least one match, images `i < j` by index.
    pub pairs: Vec<ImagePair>,
    pub pair_source: PairSource,
    /// Pairs left out while loading, by reason (e.g. "config UNDEFINED", "no matches").
    pub skipped_pairs: BTreeMap<String, usize>,
    /// Things the user should know (fallbacks, guessed focal lengths).
    pub warnings: Vec<String>,
}

/// Why a database cannot be mapped.
#[derive(Debug, thiserror::Error)]
pub enum ViewGraphError {
    #[error(transparent)]
    Database(#[from] DbError),
    #[error("{}: image {image_id} uses camera {camera_id}, which the cameras table lacks", path.display())]
    UnknownCamera {
        path: std::path::PathBuf,
        image_id: u32,
        camera_id: u32,
    },
    #[error(
        "{}: table {table}, pair ({image_id1}, {image_id2}): match ({}, {}) is out of range: \
         image {image_id1} has {keypoints1} keypoints, image {image_id2} has {keypoints2}",
        path.display(), matched[0], matched[1]
    )]
    MatchOutOfRange {
        path: std::path::PathBuf,
        table: &'static str,
        image_id1: u32,
        image_id2: u32,
        matched: [u32; 2],
        keypoints1: usize,
        keypoints2: usize,
    },
    #[error("{}: a {table} row names image {image_id}, which the images table lacks", path.display())]
    UnknownImage {
        path: std::path::PathBuf,
        table: &'static str,
        image_id: u32,
    },
}

/// Reads cameras, images, keypoints and pairs (see the module doc for which pairs).
pub fn load_view_graph(database: &ColmapDatabase) -> Result<ViewGraphInput, ViewGraphError> {
    let path = database.path().to_path_buf();
    let db_cameras = database.cameras()?;
    let mut warnings = Vec::new();
    let mut camera_index: HashMap<CameraId, usize> = HashMap::new();
    let mut cameras = Vec::with_capacity(db_cameras.len());
    let mut prior_focal_length = Vec::with_capacity(db_cameras.len());
    for (id, db_camera) in db_cameras {
        if !db_camera.prior_focal_length {
            warnings.push(format!(
                "camera {} has no focal-length prior; starting from the database's focal {:.1} px \
                 (COLMAP's guess 1.2·max(width, height)), calibrated from the pairs' fundamental \
                 matrices (unless disabled) and refined by bundle adjustment",
                id.0,
                db_camera.camera.mean_focal()
            ));
        }
        camera_index.insert(id, cameras.len());
        cameras.push(db_camera.camera);
        prior_focal_length.push(db_camera.prior_focal_length);
    }

    let db_images = database.images()?;
    let mut image_index: HashMap<ImageId, usize> = HashMap::new();
    let mut images = Vec::with_capacity(db_images.len());
    let mut image_camera = Vec::with_capacity(db_images.len());
    for (id, image) in db_images {
        let camera = *camera_index
            .get(&image.camera_id)
            .ok_or(ViewGraphError::UnknownCamera {
                path: path.clone(),
                image_id: id.0,
                camera_id: image.camera_id.0,
            })?;
        image_index.insert(id, images.len());
        images.push(image);
        image_camera.push(camera);
    }

    let mut keypoints = vec![Vec::new(); images.len()];
    for (id, rows) in database.all_keypoints()? {
        let index = *image_index.get(&id).ok_or(ViewGraphError::UnknownImage {
            path: path.clone(),
            table: "keypoints",
            image_id: id.0,
        })?;
        keypoints[index] = (0..rows.len())
            .map(|k| {
                let [x, y] = rows.xy(k);
                Vector2::new(f64::from(x), f64::from(y))
            })
            .collect();
    }

    let mut skipped_pairs: BTreeMap<String, usize> = BTreeMap::new();
    // (image 1, image 2, matches, ambiguous configuration, F with x2ᵀ·F·x1 = 0)
    type RawPair = (ImageId, ImageId, Vec<[u32; 2]>, bool, Option<Matrix3<f64>>);
    let mut raw: Vec<RawPair> = Vec::new();
    let geometries = database.two_view_geometries()?;
    let pair_source = if geometries.is_empty() {
        warnings.push(
            "the database has no two-view geometries (was `colmap exhaustive_matcher` or \
             `matches_importer` run with geometric verification?); using the raw matches"
                .to_string(),
        );
        for m in database.matches()? {
            raw.push((m.image_id1, m.image_id2, m.matches, false, None));
        }
        PairSource::RawMatches
    } else {
        for g in geometries {
            if USABLE_CONFIGS.contains(&g.config) {
                raw.push((
                    g.image_id1,
                    g.image_id2,
                    g.inlier_matches,
                    AMBIGUOUS_CONFIGS.contains(&g.config),
                    g.f,
                ));
            } else {
                *skipped_pairs
                    .entry(format!("config {}", g.config.name()))
                    .or_default() += 1;
            }
        }
        PairSource::TwoViewGeometries
    };
    let table = match pair_source {
        PairSource::TwoViewGeometries => "two_view_geometries",
        PairSource::RawMatches => "matches",
    };

    let mut pairs = Vec::with_capacity(raw.len());
    for (id1, id2, matches, ambiguous, fundamental) in raw {
        if matches.is_empty() {
            *skipped_pairs.entry("no matches".to_string()).or_default() += 1;
            continue;
        }
        let lookup = |id: ImageId| {
            image_index
                .get(&id)
                .copied()
                .ok_or(ViewGraphError::UnknownImage {
                    path: path.clone(),
                    table,
                    image_id: id.0,
                })
        };
        let (a, b) = (lookup(id1)?, lookup(id2)?);
        if a == b {
            *skipped_pairs.entry("same image".to_string()).or_default() += 1;
            continue;
        }
        // Every later stage indexes keypoints with these; an index past the end is damage
        // that would otherwise be dropped (or panic) far from its cause.
        let (n1, n2) = (keypoints[a].len(), keypoints[b].len());
        if let Some(m) = matches
            .iter()
            .find(|m| m[0] as usize >= n1 || m[1] as usize >= n2)
        {
            return Err(ViewGraphError::MatchOutOfRange {
                path: path.clone(),
                table,
                image_id1: id1.0,
                image_id2: id2.0,
                matched: *m,
                keypoints1: n1,
                keypoints2: n2,
            });
        }
        let matches: Vec<(u32, u32)> = if a < b {
            matches.iter().map(|m| (m[0], m[1])).collect()
        } else {
            matches.iter().map(|m| (m[1], m[0])).collect()
        };
        // x2ᵀ·F·x1 = 0 becomes x1ᵀ·Fᵀ·x2 = 0 when image 1 is the later index.
        let fundamental = if a < b {
            fundamental
        } else {
            fundamental.map(|f| f.transpose())
        };
        pairs.push(ImagePair {
            i: a.min(b),
            j: a.max(b),
            matches,
            ambiguous,
            fundamental,
        });
    }
    pairs.sort_by_key(|p| (p.i, p.j));

    Ok(ViewGraphInput {
        cameras,
        prior_focal_length,
        images,
        image_camera,
        keypoints,
        pairs,
        pair_source,
        skipped_pairs,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::bridges;

    #[test]
    fn bridges_are_the_edges_on_no_cycle() {
        // Triangle 0-1-2, bridge 2-3, square 3-4-5-6, bridge 6-7, a doubled edge 7-8 (a cycle of
        // two parallel edges: not a bridge), and an isolated vertex 9.
        let edges = [
            (0, 1),
            (1, 2),
            (2, 0),
            (2, 3),
            (3, 4),
            (4, 5),
            (5, 6),
            (6, 3),
            (6, 7),
            (7, 8),
            (8, 7),
        ];
        let expected = [
            false, false, false, true, false, false, false, false, true, false, false,
        ];
        assert_eq!(bridges(10, &edges), expected);
        // A chain: every edge is a bridge.
        assert_eq!(bridges(4, &[(0, 1), (1, 2), (2, 3)]), [true, true, true]);
        assert!(bridges(3, &[]).is_empty());
    }
}
