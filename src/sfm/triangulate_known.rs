//! Triangulation with known poses (COLMAP's `point_triangulator`): the input model's cameras and
//! poses stay fixed; tracks are built from the database's verified matches
//! ([`super::tracks::build_tracks`]), each track is triangulated by DLT
//! ([`crate::geometry::triangulation`]) and kept when it passes the reprojection-error and
//! triangulation-angle filters. The result is the input model with the database's keypoints as
//! `Point2D`s and the triangulated points with their tracks, so that `glomesh train` has an L_BA
//! term on it. The input model's own points and `Point2D`s are not kept.
//!
//! Images are matched between model and database by **name**: their ids may differ (a model made
//! by `scripts/nerf_to_colmap.py` numbers images in frame order, COLMAP's feature extractor in
//! file order). The output keeps the model's image and camera ids. A model image missing from the
//! database is an error; database images outside the model, and their matches, are ignored.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector2, Vector3};
use serde::Serialize;

use crate::geometry::triangulation::{max_triangulation_angle_deg, triangulate};
use crate::ids::{ImageId, Point3DId};
use crate::io::colmap_db::ColmapDatabase;
use crate::io::colmap_model::{ModelFormat, Point3D, SparseModel};

use super::output::{unmatched_points2d, OutputError, StagedOutputs, GREY};
use super::tracks::{build_tracks, TrackOptions, TrackStats};
use super::view_graph::{load_view_graph, PairSource, ViewGraphError};

/// Options of [`triangulate_known_poses`].
#[derive(Clone, Debug)]
pub struct TriangulateOptions {
    /// Union-find tracks. Same-image conflict distance GLOMAP's 10 px; *chosen* `min_views` 2 and
    /// `max_views` unlimited, as COLMAP's `point_triangulator`, which triangulates every track
    /// with two or more views (GLOMAP's 3..100 serves global positioning, which known poses
    /// do not need).
    pub tracks: TrackOptions,
    /// Observations that reproject farther than this from their keypoint are dropped, pixels
    /// (COLMAP `Mapper.filter_max_reproj_error`: 4 px). Perturbed poses need more: at 400×400 a
    /// 1.5° rotation error moves a projection by ≈ 14 px.
    pub max_reprojection_error_px: f64,
    /// Points whose largest angle between two of their rays is smaller are dropped, degrees
    /// (COLMAP `Mapper.filter_min_tri_angle`: 1.5°).
    pub min_triangulation_angle_deg: f64,
}

impl Default for TriangulateOptions {
    fn default() -> Self {
        TriangulateOptions {
            tracks: TrackOptions {
                min_views: 2,
                max_views: usize::MAX,
                ..TrackOptions::default()
            },
            max_reprojection_error_px: 4.0,
            min_triangulation_angle_deg: 1.5,
        }
    }
}

/// What [`triangulate_known_poses`] read, kept and dropped.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TriangulateStats {
    pub database: String,
    pub model_images: usize,
    /// Database images that are not in the model (ignored).
    pub ignored_database_images: usize,
    /// Image pairs between model images with at least one verified match.
    pub pairs: usize,
    pub matches: usize,
    pub tracks: TrackStats,
    /// Tracks whose DLT had no finite solution (rays parallel, or a point at infinity).
    pub dropped_degenerate: usize,
    /// Tracks left with fewer than two observations within the reprojection threshold.
    pub dropped_reprojection: usize,
    /// Tracks whose triangulation angle is below the threshold.
    pub dropped_small_angle: usize,
    /// Observations removed (reprojection error above the threshold, or behind the camera) from
    /// the points that were kept.
    pub dropped_observations: usize,
    pub points: usize,
    pub observations: usize,
    pub mean_track_length: f64,
    /// Mean over points of each point's mean reprojection error, pixels (as COLMAP reports it).
    pub mean_reprojection_error_px: f64,
}

impl std::fmt::Display for TriangulateStats {
    /// The summary `glomesh triangulate` prints: one fact per line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "database     {}", self.database)?;
        writeln!(
            f,
            "images       {} in the model ({} other database images ignored)",
            self.model_images, self.ignored_database_images
        )?;
        writeln!(
            f,
            "matches      {} in {} verified pairs",
            self.matches, self.pairs
        )?;
        let t = &self.tracks;
        writeln!(
            f,
            "tracks       {} of {} candidates ({} inconsistent, {} too short, {} too long)",
            t.kept, t.candidate_tracks, t.inconsistent, t.too_short, t.too_long
        )?;
        writeln!(
            f,
            "dropped      {} reprojection, {} small angle, {} degenerate; {} observations",
            self.dropped_reprojection,
            self.dropped_small_angle,
            self.dropped_degenerate,
            self.dropped_observations
        )?;
        writeln!(
            f,
            "points       {} ({} observations, mean track length {:.3})",
            self.points, self.observations, self.mean_track_length
        )?;
        writeln!(
            f,
            "reprojection {:.3} px mean",
            self.mean_reprojection_error_px
        )
    }
}

/// Why no model came out.
#[derive(Debug, thiserror::Error)]
pub enum TriangulateError {
    #[error(transparent)]
    Database(#[from] ViewGraphError),
    #[error("{database}: the database has no images")]
    EmptyDatabase { database: String },
    #[error("{database}: the model's image {name:?} (id {model_id}) is not in the database")]
    MissingImage {
        database: String,
        name: String,
        model_id: u32,
    },
    #[error("the model's image {name:?} uses camera {camera_id}, which the model lacks")]
    MissingCamera { name: String, camera_id: u32 },
    #[error(
        "{database}: image {name:?} is {db_width}x{db_height} in the database but its model \
         camera is {model_width}x{model_height} (keypoints would be in the wrong pixel frame)"
    )]
    SizeMismatch {
        database: String,
        name: String,
        db_width: u64,
        db_height: u64,
        model_width: u64,
        model_height: u64,
    },
    #[error("{database}: {source_table} holds no matches between the model's images")]
    NoMatches {
        database: String,
        source_table: &'static str,
    },
    #[error("{database}: no track survives triangulation ({stats:?})")]
    NoPoints {
        database: String,
        stats: Box<TriangulateStats>,
    },
}

/// The model with its points replaced by the triangulated tracks, and the statistics.
#[derive(Clone, Debug)]
pub struct TriangulateResult {
    pub model: SparseModel,
    pub stats: TriangulateStats,
}

/// A triangulated track that passed the filters.
struct KeptPoint {
    xyz: Point3<f64>,
    /// (compact image index, keypoint index)
    features: Vec<(usize, u32)>,
    /// Mean reprojection error over `features`, pixels.
    error: f64,
}

/// Triangulates the tracks of `database` with the poses and cameras of `model` (module docs).
pub fn triangulate_known_poses(
    database: &ColmapDatabase,
    model: &SparseModel,
    options: &TriangulateOptions,
) -> Result<TriangulateResult, TriangulateError> {
    let db_name = database.path().display().to_string();
    let input = load_view_graph(database)?;
    if input.images.is_empty() {
        return Err(TriangulateError::EmptyDatabase { database: db_name });
    }
    let db_index: HashMap<&str, usize> = input
        .images
        .iter()
        .enumerate()
        .map(|(i, image)| (image.name.as_str(), i))
        .collect();

    // Model images in id order get compact indices 0..n; tracks are built in those.
    let model_ids: Vec<ImageId> = model.images.keys().copied().collect();
    let mut compact_of_db = vec![usize::MAX; input.images.len()];
    let mut cams_from_world = Vec::with_capacity(model_ids.len());
    let mut cameras = Vec::with_capacity(model_ids.len());
    let mut keypoints: Vec<&[Vector2<f64>]> = Vec::with_capacity(model_ids.len());
    for (k, image) in model.images.values().enumerate() {
        let &i =
            db_index
                .get(image.name.as_str())
                .ok_or_else(|| TriangulateError::MissingImage {
                    database: db_name.clone(),
                    name: image.name.clone(),
                    model_id: image.id.0,
                })?;
        let camera =
            model
                .cameras
                .get(&image.camera_id)
                .ok_or_else(|| TriangulateError::MissingCamera {
                    name: image.name.clone(),
                    camera_id: image.camera_id.0,
                })?;
        let db_camera = &input.cameras[input.image_camera[i]];
        if (db_camera.width, db_camera.height) != (camera.width, camera.height) {
            return Err(TriangulateError::SizeMismatch {
                database: db_name,
                name: image.name.clone(),
                db_width: db_camera.width,
                db_height: db_camera.height,
                model_width: camera.width,
                model_height: camera.height,
            });
        }
        compact_of_db[i] = k;
        cams_from_world.push(image.cam_from_world);
        cameras.push(camera);
        keypoints.push(&input.keypoints[i]);
    }

    let mut stats = TriangulateStats {
        database: db_name.clone(),
        model_images: model_ids.len(),
        ignored_database_images: input.images.len() - model_ids.len(),
        ..Default::default()
    };
    let mut matches = Vec::new();
    for pair in &input.pairs {
        let (a, b) = (compact_of_db[pair.i], compact_of_db[pair.j]);
        if a == usize::MAX || b == usize::MAX {
            continue;
        }
        stats.pairs += 1;
        stats.matches += pair.matches.len();
        matches.extend(pair.matches.iter().map(|&(x, y)| ((a, x), (b, y))));
    }
    if matches.is_empty() {
        return Err(TriangulateError::NoMatches {
            database: db_name,
            source_table: match input.pair_source {
                PairSource::TwoViewGeometries => "two_view_geometries",
                PairSource::RawMatches => "matches",
            },
        });
    }
    let keypoint = |(image, k): (usize, u32)| keypoints[image].get(k as usize).copied();
    let (tracks, track_stats) = build_tracks(matches, keypoint, &options.tracks);
    stats.tracks = track_stats;

    let reprojection_error = |image: usize, k: u32, xyz: &Point3<f64>| -> f64 {
        match (
            cameras[image].project((cams_from_world[image] * xyz).coords),
            keypoint((image, k)),
        ) {
            (Some(projected), Some(observed)) => (projected - observed).norm(),
            _ => f64::INFINITY,
        }
    };
    let mut points: Vec<KeptPoint> = Vec::new();
    for track in tracks {
        let mut features = track;
        let mut removed = 0;
        // DLT over all features, then drop the worst one while it fails the threshold: a
        // single wrong match pulls the DLT point off every ray, so filtering all features at
        // once against that point would lose good observations with it.
        let point = loop {
            let poses: Vec<_> = features.iter().map(|&(i, _)| cams_from_world[i]).collect();
            let normalized: Vec<_> = features
                .iter()
                .filter_map(|&f| keypoint(f).map(|px| cameras[f.0].image_to_normalized(px)))
                .collect();
            let Some(xyz) = triangulate(&poses, &normalized) else {
                break None;
            };
            let errors: Vec<f64> = features
                .iter()
                .map(|&(i, k)| reprojection_error(i, k, &xyz))
                .collect();
            let (worst, &max_error) = errors
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .unwrap_or((0, &0.0));
            if max_error <= options.max_reprojection_error_px {
                let mean = errors.iter().sum::<f64>() / errors.len() as f64;
                break Some((xyz, mean));
            }
            features.remove(worst);
            removed += 1;
            if features.len() < 2 {
                break Some((xyz, f64::INFINITY));
            }
        };
        match point {
            None => stats.dropped_degenerate += 1,
            Some((_, error)) if !error.is_finite() => stats.dropped_reprojection += 1,
            Some((xyz, error)) => {
                let poses: Vec<_> = features.iter().map(|&(i, _)| cams_from_world[i]).collect();
                if max_triangulation_angle_deg(&poses, &xyz) < options.min_triangulation_angle_deg {
                    stats.dropped_small_angle += 1;
                } else {
                    stats.dropped_observations += removed;
                    points.push(KeptPoint {
                        xyz,
                        features,
                        error,
                    });
                }
            }
        }
    }
    if points.is_empty() {
        return Err(TriangulateError::NoPoints {
            database: db_name,
            stats: Box::new(stats),
        });
    }

    let mut out = SparseModel {
        cameras: model.cameras.clone(),
        ..Default::default()
    };
    let mut points2d = unmatched_points2d(&keypoints);
    let mut error_sum = 0.0;
    for (
        n,
        KeptPoint {
            xyz,
            features,
            error,
        },
    ) in points.iter().enumerate()
    {
        let id = Point3DId(n as u64 + 1);
        for &(image, k) in features {
            points2d[image][k as usize].point3d_id = Some(id);
        }
        stats.observations += features.len();
        error_sum += error;
        out.points.insert(
            id,
            Point3D {
                xyz: Vector3::from(xyz.coords),
                rgb: GREY,
                error: *error,
                track: features
                    .iter()
                    .map(|&(image, k)| (model_ids[image], k))
                    .collect(),
            },
        );
    }
    for (k, image) in model.images.values().enumerate() {
        let mut image = image.clone();
        image.points2d = std::mem::take(&mut points2d[k]);
        out.images.insert(image.id, image);
    }
    stats.points = points.len();
    stats.mean_track_length = stats.observations as f64 / points.len() as f64;
    stats.mean_reprojection_error_px = error_sum / points.len() as f64;
    Ok(TriangulateResult { model: out, stats })
}

/// Where [`write_triangulated`] put the model.
#[derive(Clone, Debug)]
pub struct TriangulatedPaths {
    pub model: PathBuf,
    pub text_model: Option<PathBuf>,
}

/// Writes the model to `output` (binary, like `glomesh sfm`'s `OUTPUT/0`) and, with `text`, to
/// the sibling `<output>-txt`, both or neither (a failed write leaves the old ones).
pub fn write_triangulated(
    output: &Path,
    model: &SparseModel,
    text: bool,
) -> Result<TriangulatedPaths, OutputError> {
    if let Some(parent) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|source| OutputError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let parent = output.parent().filter(|p| !p.as_os_str().is_empty());
    let parent = parent.unwrap_or(Path::new("."));
    super::output_commit::recover(parent, &[&name, &format!("{name}-txt")]).map_err(|source| {
        OutputError::Io {
            path: parent.to_path_buf(),
            source,
        }
    })?;
    let mut staged = StagedOutputs::default();
    staged.model(output, model, ModelFormat::Binary)?;
    let text_model = if text {
        let mut name = output.as_os_str().to_owned();
        name.push("-txt");
        let dir = PathBuf::from(name);
        staged.model(&dir, model, ModelFormat::Text)?;
        Some(dir)
    } else {
        None
    };
    staged.commit()?;
    Ok(TriangulatedPaths {
        model: output.to_path_buf(),
        text_model,
    })
}
