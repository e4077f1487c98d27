//! Path F as one stage: a folder of photos → XFeat features → pairs → matches → geometric
//! verification → a COLMAP 3.8 `database.db`, written atomically, with per-stage timings.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, CameraModel};
use crate::ids::{CameraId, ImageId};
use crate::io::colmap_db::{
    DatabaseWriter, DbCamera, DbError, DbImage, Descriptors, Keypoints, TwoViewConfig,
};
use crate::pipeline::config::{check, BadValue};

use super::lighterglue::{LighterGlue, LighterGlueError, LighterGlueOptions};
use super::pairs::{select_pairs, xfeat_vlad, PairOptions};
use super::verify::{matcher_row, verify_pair, VerifyOptions};
use super::weights::{self, WeightsError};
use super::xfeat::{
    extraction_size, to_colmap_xy, XFeat, XFeatError, XFeatFeatures, XFeatOptions, DESCRIPTOR_DIM,
    STRIDE,
};

/// The matcher of each pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Matcher {
    /// LighterGlue (XFeat's 6-layer LightGlue): GloSplat-F's matcher.
    Lighterglue,
    /// Mutual nearest neighbours of the descriptors (XFeat's own `match`): ~50× cheaper, fewer
    /// and noisier matches.
    Mnn,
}

/// Options of path F.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PathFOptions {
    pub xfeat: XFeatOptions,
    pub pairs: PairOptions,
    pub matcher: Matcher,
    pub lighterglue: LighterGlueOptions,
    /// MNN: minimum cosine similarity (XFeat's `match` default 0.82).
    pub min_cossim: f32,
    pub verify: VerifyOptions,
    /// One camera per image instead of one per image size (COLMAP's `single_camera` off).
    pub camera_per_image: bool,
    /// The directory holding `xfeat.pt` and `xfeat-lighterglue.pt` (None: $GLOMESH_XFEAT_WEIGHTS,
    /// then the fetch script's cache).
    pub weights: Option<PathBuf>,
}

impl Default for PathFOptions {
    fn default() -> Self {
        Self {
            xfeat: XFeatOptions::default(),
            pairs: PairOptions::default(),
            matcher: Matcher::Lighterglue,
            lighterglue: LighterGlueOptions::default(),
            min_cossim: 0.82,
            verify: VerifyOptions::default(),
            camera_per_image: false,
            weights: None,
        }
    }
}

impl PathFOptions {
    /// Every range check of path F's options (`glomesh features`' flags and the config's
    /// `[features.xfeat]` alike), the first failure named as the config names it.
    pub fn check(&self) -> Result<(), BadValue> {
        let (x, p, g, v) = (&self.xfeat, &self.pairs, &self.lighterglue, &self.verify);
        let unit = |x: f64| (0.0..=1.0).contains(&x);
        let (in_unit, one) = ("must be in [0, 1]", "must be at least 1");
        let sec = "features.xfeat.xfeat";
        check(
            x.max_keypoints >= 1,
            sec,
            "max_keypoints",
            x.max_keypoints,
            one,
        )?;
        let (size, what) = (x.max_image_size, "must be at least 32 (XFeat's stride)");
        check(size >= STRIDE, sec, "max_image_size", size, what)?;
        let t = f64::from(x.detection_threshold);
        check(unit(t), sec, "detection_threshold", t, in_unit)?;
        let (sec, what) = (
            "features.xfeat.pairs",
            "must be at least 1 (0 chooses no pair)",
        );
        check(p.k >= 1, sec, "k", p.k, what)?;
        // Retrieval without sequential neighbours is overlap 0.
        let sequential = p.mode == super::pairs::PairMode::Sequential;
        check(
            p.overlap >= 1 || !sequential,
            sec,
            "overlap",
            p.overlap,
            what,
        )?;
        check(p.vlad_words >= 1, sec, "vlad_words", p.vlad_words, one)?;
        let sec = "features.xfeat.lighterglue";
        let t = f64::from(g.filter_threshold);
        check(unit(t), sec, "filter_threshold", t, in_unit)?;
        let (w, what) = (
            f64::from(g.width_confidence),
            "must be at most 1 (≤ 0: no pruning)",
        );
        check(w <= 1.0, sec, "width_confidence", w, what)?;
        let c = f64::from(self.min_cossim);
        let what = "must be in [−1, 1]";
        check(
            (-1.0..=1.0).contains(&c),
            "features.xfeat",
            "min_cossim",
            c,
            what,
        )?;
        let sec = "features.xfeat.verify";
        let (e, what) = (v.max_error, "must be above 0 (pixels)");
        check(e > 0.0 && e.is_finite(), sec, "max_error", e, what)?;
        let (c, what) = (v.confidence, "must be in (0, 1)");
        check(c > 0.0 && c < 1.0, sec, "confidence", c, what)?;
        let (lo, hi) = (v.min_num_trials, v.max_num_trials);
        let what = "must be at least 1 and at most max_num_trials";
        check(lo >= 1 && lo <= hi, sec, "min_num_trials", lo, what)?;
        let (r, what) = (v.min_inlier_ratio, "must be in (0, 1]");
        check(r > 0.0 && r <= 1.0, sec, "min_inlier_ratio", r, what)?;
        let (n, what) = (v.min_num_inliers, "must be at least 5 (E's minimal sample)");
        check(n >= 5, sec, "min_num_inliers", n, what)?;
        let r = v.min_e_f_inlier_ratio;
        check(unit(r), sec, "min_e_f_inlier_ratio", r, in_unit)?;
        let r = v.max_h_inlier_ratio;
        check(unit(r), sec, "max_h_inlier_ratio", r, in_unit)
    }
}

/// What the stage did, and how long each step took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PathFReport {
    /// The weights directory used.
    pub weights: PathBuf,
    pub images: usize,
    /// Photos in which XFeat found no keypoint (flat or black images).
    pub images_without_keypoints: Vec<String>,
    pub cameras: usize,
    pub keypoints_per_image: f64,
    pub pairs: usize,
    pub matches_per_pair: f64,
    /// Pairs whose verification found a geometry (any config but DEGENERATE/UNDEFINED).
    pub verified_pairs: usize,
    pub inliers_per_verified_pair: f64,
    pub seconds_load: f64,
    pub seconds_extract: f64,
    pub seconds_pairs: f64,
    pub seconds_match: f64,
    pub seconds_verify: f64,
    pub seconds_write: f64,
    pub seconds_total: f64,
    pub ms_per_image_extract: f64,
    pub ms_per_pair_match: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum PathFError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {found} photo(s) (.jpg, .jpeg, .png; subfolders are not read); matching needs at least 2", dir.display())]
    TooFewPhotos { dir: PathBuf, found: usize },
    #[error("{}: not a readable image: {message}", path.display())]
    Unreadable { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Extract { path: PathBuf, source: XFeatError },
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Model(#[from] XFeatError),
    #[error(transparent)]
    Matcher(#[from] LighterGlueError),
    #[error("{} ↔ {}: {message}", a, b)]
    Match {
        a: String,
        b: String,
        message: String,
    },
    #[error(transparent)]
    Database(#[from] DbError),
    #[error(transparent)]
    Mask(#[from] super::mask::MaskError),
}

/// The photos in `dir`, sorted by name, each readable and large enough for XFeat at its
/// extraction size.
pub fn list_photos(dir: &Path, options: &XFeatOptions) -> Result<Vec<PathBuf>, PathFError> {
    let paths = crate::io::images::photos_in(dir).map_err(|source| PathFError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    if paths.len() < 2 {
        return Err(PathFError::TooFewPhotos {
            dir: dir.to_path_buf(),
            found: paths.len(),
        });
    }
    // Before any work: decoders fill a cut-short JPEG with grey instead of failing.
    if let Some(path) = paths
        .iter()
        .find(|p| p.file_name().and_then(|n| n.to_str()).is_none())
    {
        return Err(PathFError::Unreadable {
            path: path.clone(),
            message: "the file name is not UTF-8 (a COLMAP database stores names as text)"
                .to_string(),
        });
    }
    for path in &paths {
        let (width, height) =
            crate::io::images::image_size(path).map_err(|e| PathFError::Unreadable {
                path: path.clone(),
                message: e.kind.to_string(),
            })?;
        extraction_size(width, height, options).map_err(|source| PathFError::Extract {
            path: path.clone(),
            source,
        })?;
    }
    Ok(paths)
}

/// XFeat, and LighterGlue when it is the matcher, with the directory they were read from.
pub struct Networks {
    pub xfeat: XFeat,
    pub lighterglue: Option<LighterGlue>,
    pub weights: PathBuf,
}

/// Loads the networks `options` need: from `options.weights`, else [`weights::weights_dir`].
pub fn load_networks(options: &PathFOptions) -> Result<Networks, PathFError> {
    let dir = options.weights.clone().unwrap_or_else(weights::weights_dir);
    let xfeat = XFeat::load(&weights::weights_file(&dir, weights::XFEAT_FILE)?)?;
    let lighterglue = match options.matcher {
        Matcher::Lighterglue => Some(LighterGlue::load(&weights::weights_file(
            &dir,
            weights::LIGHTERGLUE_FILE,
        )?)?),
        Matcher::Mnn => None,
    };
    Ok(Networks {
        xfeat,
        lighterglue,
        weights: dir,
    })
}

fn progress(shown: bool, len: usize, what: &str) -> indicatif::ProgressBar {
    let bar = if shown {
        indicatif::ProgressBar::new(len as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what:>8} {{bar:30}} {{pos}}/{{len}} {{per_sec}} eta {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Runs path F on the photos in `images` and writes `database` (which must not exist). With
/// `masks` (COLMAP's convention, [`super::mask`]) only the keypoints on the object are kept.
pub fn run(
    images: &Path,
    masks: Option<&Path>,
    database: &Path,
    options: &PathFOptions,
    show_progress: bool,
) -> Result<PathFReport, PathFError> {
    let start = Instant::now();
    let mut report = PathFReport::default();
    let paths = list_photos(images, &options.xfeat)?;
    if let Some(dir) = masks {
        super::mask::check_masks(dir, &paths)?;
    }
    let Networks {
        xfeat,
        lighterglue: glue,
        weights: dir,
    } = load_networks(options)?;
    // Opened before the work, so that an existing file or an unwritable folder is refused at
    // once; dropped on any error below, it leaves nothing behind.
    let mut db = DatabaseWriter::create(database)?;
    report.weights = dir;
    report.seconds_load = start.elapsed().as_secs_f64();

    let t = Instant::now();
    let bar = progress(show_progress, paths.len(), "extract");
    let mut features = Vec::with_capacity(paths.len());
    for path in &paths {
        // The format from the content, and the checks of every other reader (a cut JPEG, a
        // header that declares more pixels than the file can hold).
        let rgb = crate::io::images::read_rgb8(path).map_err(|e| PathFError::Unreadable {
            path: path.clone(),
            message: e.kind.to_string(),
        })?;
        let f = xfeat
            .detect_and_compute_photo(&rgb, &options.xfeat)
            .map_err(|source| PathFError::Extract {
                path: path.clone(),
                source,
            })?;
        features.push(match masks {
            Some(dir) => super::mask::keep_inside(f, &super::mask::read_mask(dir, path)?),
            None => f,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    report.seconds_extract = t.elapsed().as_secs_f64();

    let names: Vec<String> = paths
        .iter()
        .map(|p| {
            p.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let t = Instant::now();
    let pairs = select_pairs(&names, &options.pairs, || {
        Ok::<_, PathFError>(xfeat_vlad(&features, &options.pairs))
    })?;
    report.seconds_pairs = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let bar = progress(show_progress, pairs.len(), "match");
    let mut matches = Vec::with_capacity(pairs.len());
    for &(i, j) in &pairs {
        let (a, b) = (&features[i], &features[j]);
        let m = match &glue {
            Some(glue) => glue
                .match_pair(
                    &a.keypoints,
                    &a.descriptors,
                    a.image_size,
                    &b.keypoints,
                    &b.descriptors,
                    b.image_size,
                    &options.lighterglue,
                )?
                .into_iter()
                .map(|m| [m.index0, m.index1])
                .collect(),
            None => super::mnn::mutual_nearest(a, b, options.min_cossim).map_err(|e| {
                PathFError::Match {
                    a: names[i].clone(),
                    b: names[j].clone(),
                    message: e.to_string(),
                }
            })?,
        };
        matches.push(m);
        bar.inc(1);
    }
    bar.finish_and_clear();
    report.seconds_match = t.elapsed().as_secs_f64();

    let priors: Vec<Option<f64>> = paths
        .iter()
        .zip(&features)
        .map(|(p, f)| crate::io::exif::focal_prior_px(p, f.image_size.0, f.image_size.1))
        .collect();
    let (cameras, camera_of_image) = cameras_for(&features, &priors, options.camera_per_image);
    let camera_of = |i: usize| &cameras[camera_of_image[i]];
    // COLMAP's pixel convention, once: the database stores it, the verification reads it.
    let colmap_xy: Vec<Vec<[f32; 2]>> = features
        .iter()
        .map(|f| f.keypoints.iter().map(|&p| to_colmap_xy(p)).collect())
        .collect();
    let colmap_xy_f64: Vec<Vec<[f64; 2]>> = colmap_xy
        .iter()
        .map(|xy| xy.iter().map(|q| [q[0] as f64, q[1] as f64]).collect())
        .collect();
    let t = Instant::now();
    let id = |i: usize| ImageId(i as u32 + 1);
    let geometries: Vec<_> = pairs
        .par_iter()
        .zip(&matches)
        .map(|(&(i, j), m)| {
            // Below the minimum inlier count COLMAP's matcher writes an UNDEFINED row.
            matcher_row(
                verify_pair(
                    camera_of(i),
                    camera_of(j),
                    &colmap_xy_f64[i],
                    &colmap_xy_f64[j],
                    m,
                    id(i),
                    id(j),
                    &options.verify,
                ),
                &options.verify,
            )
        })
        .collect();
    report.seconds_verify = t.elapsed().as_secs_f64();

    let t = Instant::now();
    for c in &cameras {
        db.add_camera(c)?;
    }
    for (i, f) in features.iter().enumerate() {
        let camera_id = camera_of(i).camera.id;
        db.add_image(&DbImage::new(id(i), names[i].clone(), camera_id))?;
        db.add_keypoints(id(i), &Keypoints::from_xy(&colmap_xy[i]))?;
        db.add_descriptors(
            id(i),
            &Descriptors::from_unit_f32(&f.descriptors, DESCRIPTOR_DIM),
        )?;
    }
    for ((&(i, j), m), g) in pairs.iter().zip(&matches).zip(&geometries) {
        db.add_matches(id(i), id(j), m)?;
        db.add_two_view_geometry(g)?;
    }
    db.finish()?;
    report.seconds_write = t.elapsed().as_secs_f64();

    let verified: Vec<_> = geometries
        .iter()
        .filter(|g| {
            !matches!(
                g.config,
                TwoViewConfig::Degenerate | TwoViewConfig::Undefined
            )
        })
        .collect();
    report.images = features.len();
    report.images_without_keypoints = features
        .iter()
        .zip(&names)
        .filter(|(f, _)| f.is_empty())
        .map(|(_, n)| n.clone())
        .collect();
    report.cameras = cameras.len();
    report.keypoints_per_image = mean(features.iter().map(XFeatFeatures::len));
    report.pairs = pairs.len();
    report.matches_per_pair = mean(matches.iter().map(Vec::len));
    report.verified_pairs = verified.len();
    report.inliers_per_verified_pair = mean(verified.iter().map(|g| g.inlier_matches.len()));
    report.seconds_total = start.elapsed().as_secs_f64();
    report.ms_per_image_extract = 1e3 * report.seconds_extract / features.len().max(1) as f64;
    report.ms_per_pair_match = 1e3 * report.seconds_match / pairs.len().max(1) as f64;
    Ok(report)
}

fn mean(values: impl Iterator<Item = usize>) -> f64 {
    let (sum, n) = values.fold((0usize, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        0.0
    } else {
        sum as f64 / n as f64
    }
}

/// COLMAP's default camera: SIMPLE_RADIAL, the EXIF focal as a prior where the photo has one,
/// else the guess 1.2·max(w, h) without a prior (our mapper calibrates it from the fundamental
/// matrices).
fn default_camera(id: CameraId, (w, h): (u32, u32), prior: Option<f64>) -> DbCamera {
    let model = CameraModel::SimpleRadial;
    let focal = prior.unwrap_or(1.2 * f64::from(w.max(h)));
    let params = model.default_params(focal, u64::from(w), u64::from(h));
    DbCamera {
        camera: Camera {
            id,
            model,
            width: u64::from(w),
            height: u64::from(h),
            params,
        },
        prior_focal_length: prior.is_some(),
    }
}

/// One camera per image, or one per distinct image size (in order of first appearance, with the
/// first such photo's EXIF prior); and each image's index into those cameras.
fn cameras_for(
    features: &[XFeatFeatures],
    priors: &[Option<f64>],
    per_image: bool,
) -> (Vec<DbCamera>, Vec<usize>) {
    let mut cameras: Vec<DbCamera> = Vec::new();
    let mut camera_of_image = Vec::with_capacity(features.len());
    for (i, f) in features.iter().enumerate() {
        let (w, h) = f.image_size;
        let shared = cameras
            .iter()
            .position(|c| c.camera.width == u64::from(w) && c.camera.height == u64::from(h))
            .filter(|_| !per_image);
        let index = shared.unwrap_or_else(|| {
            let id = CameraId(cameras.len() as u32 + 1);
            cameras.push(default_camera(id, f.image_size, priors[i]));
            cameras.len() - 1
        });
        camera_of_image.push(index);
    }
    (cameras, camera_of_image)
}
