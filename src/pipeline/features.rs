//! Stage 1 of `reconstruct`: features and matches of the photos in a COLMAP `database.db`.
//! Path A runs COLMAP's SIFT feature extractor and matcher as subprocesses, their logs kept
//! beside the database, their progress lines parsed into a progress bar; path F runs XFeat and
//! LighterGlue in-process ([`crate::features::stage`]), its report in `features.json`. The photos
//! are checked first (count, readable, one size), so a bad folder is one line here, not a log.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::features::db_retrieval::{self, DbRetrievalError};
use crate::features::pairs::{PairMode, PairOptions};
use crate::features::stage::{PathFError, PathFOptions};

/// Which features and matcher make the database.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Extractor {
    /// Path A: COLMAP's SIFT and its matcher (subprocesses).
    #[default]
    Colmap,
    /// Path F: XFeat keypoints and LighterGlue matches, in-process on the CPU
    /// (`glomesh features`; weights from `scripts/fetch-xfeat-weights.sh`).
    Xfeat,
}

/// How image pairs are chosen for matching.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Matching {
    /// Every pair (COLMAP `exhaustive_matcher`): best for up to a few hundred photos.
    Exhaustive,
    /// Each photo with its neighbours in name order (COLMAP `sequential_matcher`): video frames.
    Sequential,
    /// Each photo with its nearest photos by a global descriptor (VLAD of the photos' own SIFT
    /// or XFeat descriptors), plus neighbours in the order of the numbers where the names are
    /// numbered; every pair while the photos are no more than `k` + 1.
    Retrieval,
}

impl From<Matching> for PairMode {
    fn from(matching: Matching) -> Self {
        match matching {
            Matching::Exhaustive => Self::Exhaustive,
            Matching::Sequential => Self::Sequential,
            Matching::Retrieval => Self::Retrieval,
        }
    }
}

impl From<PairMode> for Matching {
    fn from(mode: PairMode) -> Self {
        match mode {
            PairMode::Exhaustive => Self::Exhaustive,
            PairMode::Sequential => Self::Sequential,
            PairMode::Retrieval => Self::Retrieval,
        }
    }
}

/// Options of the features stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureOptions {
    /// Path A (COLMAP SIFT) or path F (XFeat + LighterGlue).
    pub extractor: Extractor,
    /// `None`: path A exhaustive up to 200 photos and sequential above (COLMAP's own advice);
    /// path F its `xfeat.pairs.mode` (retrieval, GloSplat-F's pairs: every pair up to
    /// `xfeat.pairs.k` + 1 photos). With path F, a value must agree with that mode
    /// (`--matching` sets both).
    pub matching: Option<Matching>,
    /// Path A: SIFT features per image (COLMAP's default 8192; 4096 halves matching time).
    pub max_features: u32,
    /// Path A with retrieval matching: nearest photos per photo (GloSplat-F's k = 20, SPEC §8;
    /// path F's is `xfeat.pairs.k`).
    pub retrieval_k: usize,
    /// The COLMAP binary (path A, and `--compare-colmap`).
    pub colmap: PathBuf,
    /// Path F's options (`glomesh features`' flags).
    pub xfeat: PathFOptions,
}

impl Default for FeatureOptions {
    fn default() -> Self {
        Self {
            extractor: Extractor::Colmap,
            matching: None,
            max_features: 4096,
            retrieval_k: 20,
            colmap: PathBuf::from("colmap"),
            xfeat: PathFOptions::default(),
        }
    }
}

impl FeatureOptions {
    /// Path A's retrieval: `retrieval_k`, and the pair defaults for the rest (COLMAP's
    /// sequential overlap 10 for numbered names, a codebook of 32 words).
    pub fn colmap_retrieval(&self) -> PairOptions {
        PairOptions {
            mode: PairMode::Retrieval,
            k: self.retrieval_k,
            ..PairOptions::default()
        }
    }

    /// Whether path A chooses pairs by retrieval for `photos` photos: not where the `k` nearest
    /// are every photo, which COLMAP's exhaustive matcher pairs at once.
    fn colmap_retrieves(&self, photos: usize) -> bool {
        self.matching_for(photos) == Matching::Retrieval && photos > self.retrieval_k + 1
    }

    /// The pairs matched for `photos` photos.
    pub fn matching_for(&self, photos: usize) -> Matching {
        self.matching.unwrap_or(match self.extractor {
            Extractor::Xfeat => self.xfeat.pairs.mode.into(),
            Extractor::Colmap if photos <= 200 => Matching::Exhaustive,
            Extractor::Colmap => Matching::Sequential,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {found} photo(s) (.jpg, .jpeg, .png; subfolders are not read); a reconstruction needs at least 2", dir.display())]
    TooFewPhotos { dir: PathBuf, found: usize },
    #[error("{}: not a readable image: {message}", path.display())]
    Unreadable { path: PathBuf, message: String },
    #[error(
        "{}: {width}×{height}, but {} is {w0}×{h0}; the photos must share one camera (one size)",
        path.display(), first.display()
    )]
    MixedSizes {
        path: PathBuf,
        width: u32,
        height: u32,
        first: PathBuf,
        w0: u32,
        h0: u32,
    },
    #[error("{}: {message}", path.display())]
    Mask { path: PathBuf, message: String },
    #[error("`{}` not found: install COLMAP (`apt-get install colmap`) or pass its path", colmap.display())]
    NoColmap { colmap: PathBuf },
    /// Boxed: path F's errors are large, and this enum is returned by every check.
    #[error(transparent)]
    PathF(Box<PathFError>),
    #[error(
        "{}: a space or line break in the name, or a leading #, which COLMAP's match list cannot \
         hold (retrieval matching with --features colmap); rename it, or use exhaustive or \
         sequential matching",
        path.display()
    )]
    NameUnfitForMatchList { path: PathBuf },
    #[error(transparent)]
    Retrieval(#[from] DbRetrievalError),
    #[error("colmap {step} failed (exit {code}); its log: {}", log.display())]
    Colmap {
        step: &'static str,
        code: i32,
        log: PathBuf,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FeatureError + '_ {
    move |source| FeatureError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The photos in `dir` (sorted by name), after checking that there are at least two, that each
/// decodes its header and is not cut short, and that all have one size. Returns `(path, width, height)`.
pub fn check_photos(dir: &Path) -> Result<Vec<(PathBuf, u32, u32)>, FeatureError> {
    let paths = crate::io::images::photos_in(dir).map_err(io_err(dir))?;
    if paths.len() < 2 {
        return Err(FeatureError::TooFewPhotos {
            dir: dir.to_path_buf(),
            found: paths.len(),
        });
    }
    let mut out = Vec::with_capacity(paths.len());
    for path in paths {
        // The header alone reads a cut JPEG's size; COLMAP then extracted no features from
        // it and the mapper said "the view graph is empty".
        let (width, height) =
            crate::io::images::image_size(&path).map_err(|e| FeatureError::Unreadable {
                path: path.clone(),
                message: e.kind.to_string(),
            })?;
        if let Some((first, w0, h0)) = out.first().cloned() {
            if (w0, h0) != (width, height) {
                return Err(FeatureError::MixedSizes {
                    path,
                    width,
                    height,
                    first,
                    w0,
                    h0,
                });
            }
        }
        out.push((path, width, height));
    }
    Ok(out)
}

/// Checks that `options.colmap` names a program (a path to a file, or a name found on the PATH)
/// before anything is written: a missing COLMAP is one line, not a half-made run directory.
pub fn check_colmap(options: &FeatureOptions) -> Result<(), FeatureError> {
    let colmap = &options.colmap;
    let found = if colmap.components().count() > 1 {
        colmap.is_file()
    } else {
        std::env::var_os("PATH")
            .is_some_and(|path| std::env::split_paths(&path).any(|dir| dir.join(colmap).is_file()))
    };
    if found {
        Ok(())
    } else {
        Err(FeatureError::NoColmap {
            colmap: colmap.clone(),
        })
    }
}

impl From<PathFError> for FeatureError {
    fn from(error: PathFError) -> Self {
        Self::PathF(Box::new(error))
    }
}

/// Checks, before anything is written, that the chosen path can run: COLMAP found (path A, or
/// `colmap_too` for a comparison), path F's weights readable and every photo large enough at
/// its extraction size, and no option the path cannot honour.
pub fn check_extractor(
    options: &FeatureOptions,
    photos: &[(PathBuf, u32, u32)],
    colmap_too: bool,
) -> Result<(), FeatureError> {
    match options.extractor {
        Extractor::Colmap => {
            if options.colmap_retrieves(photos.len()) {
                if let Some((path, _, _)) = photos.iter().find(|(p, _, _)| {
                    !db_retrieval::name_fits_match_list(
                        &p.file_name().unwrap_or_default().to_string_lossy(),
                    )
                }) {
                    return Err(FeatureError::NameUnfitForMatchList { path: path.clone() });
                }
            }
            check_colmap(options)
        }
        Extractor::Xfeat => {
            for (path, width, height) in photos {
                crate::features::xfeat::extraction_size(*width, *height, &options.xfeat.xfeat)
                    .map_err(|source| PathFError::Extract {
                        path: path.clone(),
                        source,
                    })?;
            }
            // Reading the weights (well under a second) finds missing and corrupt files alike.
            crate::features::stage::load_networks(&options.xfeat)?;
            if colmap_too {
                check_colmap(options)?;
            }
            Ok(())
        }
    }
}

/// Runs `colmap <step> args…` with its output in `log`, feeding lines that match `progress`
/// (e.g. "Processed file [3/12]") to `bar`.
fn run_colmap(
    options: &FeatureOptions,
    step: &'static str,
    args: &[&str],
    log: &Path,
    bar: &indicatif::ProgressBar,
) -> Result<(), FeatureError> {
    let mut child = Command::new(&options.colmap)
        .arg(step)
        .args(args)
        .env("QT_QPA_PLATFORM", "offscreen")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => FeatureError::NoColmap {
                colmap: options.colmap.clone(),
            },
            _ => io_err(&options.colmap)(e),
        })?;
    let stderr = child.stderr.take();
    // COLMAP logs through glog on stderr; its progress lines go to stdout.
    let err_thread = std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(s) = stderr {
            for line in BufReader::new(s).lines().map_while(Result::ok) {
                text.push_str(&line);
                text.push('\n');
            }
        }
        text
    });
    let mut text = String::new();
    if let Some(out) = child.stdout.take() {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if let Some((done, total)) = bracket_progress(&line) {
                bar.set_length(total);
                bar.set_position(done);
            }
            text.push_str(&line);
            text.push('\n');
        }
    }
    let status = child.wait().map_err(io_err(&options.colmap))?;
    text.push_str(&err_thread.join().unwrap_or_default());
    std::fs::write(log, text).map_err(io_err(log))?;
    if !status.success() {
        return Err(FeatureError::Colmap {
            step,
            code: status.code().unwrap_or(-1),
            log: log.to_path_buf(),
        });
    }
    Ok(())
}

/// `(done, total)` from COLMAP's "… [3/12]" or "Matching block [1/2, 2/2]" progress lines (the
/// last bracket pair wins).
pub fn bracket_progress(line: &str) -> Option<(u64, u64)> {
    let inner = line.rsplit_once('[')?.1.split_once(']')?.0;
    let last = inner.rsplit(',').next()?.trim();
    let (done, total) = last.split_once('/')?;
    Some((done.trim().parse().ok()?, total.trim().parse().ok()?))
}

/// Where the features stage puts the photos composited onto white by their masks.
pub const PHOTOS_ON_WHITE: &str = "photos-on-white";

/// The options that shape the database (what the stage's manifest hashes): the chosen path's,
/// path F's with the pairs it will match in `xfeat.pairs.mode`.
pub fn options_in_effect(options: &FeatureOptions) -> serde_json::Value {
    let mut options = options.clone();
    if options.extractor == Extractor::Xfeat {
        // Path F's matching does not depend on the photo count.
        options.xfeat.pairs.mode = options.matching_for(0).into();
        options.matching = None;
        // The networks that run: other weights, other features.
        let weights = options.xfeat.weights.take();
        options.xfeat.weights = Some(weights.unwrap_or_else(crate::features::weights::weights_dir));
    }
    let mut value = serde_json::to_value(&options).unwrap_or_default();
    if let Some(map) = value.as_object_mut() {
        match options.extractor {
            // Exactly the keys path A hashed before path F existed: its runs are not redone.
            Extractor::Colmap => {
                map.remove("xfeat");
                map.remove("extractor");
                if options.matching != Some(Matching::Retrieval) {
                    map.remove("retrieval_k");
                }
            }
            Extractor::Xfeat => {
                for unused in ["max_features", "retrieval_k", "colmap"] {
                    map.remove(unused);
                }
                let unused = match options.xfeat.matcher {
                    crate::features::stage::Matcher::Lighterglue => "min_cossim",
                    crate::features::stage::Matcher::Mnn => "lighterglue",
                };
                if let Some(path_f) = map.get_mut("xfeat").and_then(|x| x.as_object_mut()) {
                    path_f.remove(unused);
                }
            }
        };
    }
    value
}

/// `dir/database.db`, an older one removed (a rerun of the stage starts from nothing).
fn fresh_database(dir: &Path) -> Result<PathBuf, FeatureError> {
    let database = dir.join("database.db");
    if database.exists() {
        std::fs::remove_file(&database).map_err(io_err(&database))?;
    }
    Ok(database)
}

/// Path F's report in the features stage's folder.
pub const PATH_F_REPORT: &str = "features.json";

/// Extracts and matches features of the photos in `images` into `dir/database.db` by the
/// options' extractor ([`Extractor`]). With `masks` either path keeps features only where the
/// photo's mask shows the object ([`super::masks`]: written binarized to `dir/masks`, and the
/// photos composited onto white to `dir/`[`PHOTOS_ON_WHITE`]).
pub fn extract_and_match(
    images: &Path,
    masks: Option<&Path>,
    dir: &Path,
    photos: &[(PathBuf, u32, u32)],
    options: &FeatureOptions,
    progress: bool,
) -> Result<PathBuf, FeatureError> {
    let mask_dir = masks
        .map(|m| {
            let on_white = dir.join(PHOTOS_ON_WHITE);
            super::masks::prepare_masks(m, photos, &dir.join("masks"), Some(&on_white))
        })
        .transpose()?;
    if options.extractor == Extractor::Xfeat {
        let masks = mask_dir.as_deref();
        return xfeat_extract_and_match(images, masks, dir, photos.len(), options, progress);
    }
    let mask_dir = mask_dir.map(|d| d.to_string_lossy().to_string());
    let count = photos.len();
    // COLMAP reads subfolders too: give it exactly the photos that were checked and hashed.
    let list_path = dir.join("image_list.txt");
    let names: String = photos
        .iter()
        .filter_map(|(p, _, _)| p.file_name().map(|n| format!("{}\n", n.to_string_lossy())))
        .collect();
    std::fs::write(&list_path, names).map_err(io_err(&list_path))?;
    let list = list_path.to_string_lossy().to_string();
    let database = fresh_database(dir)?;
    let db = database.to_string_lossy().to_string();
    let img = images.to_string_lossy().to_string();
    let max = options.max_features.to_string();
    let bar = if progress {
        indicatif::ProgressBar::new(count as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_message("features");
    let mut extract = vec![
        "--database_path",
        &db,
        "--image_path",
        &img,
        "--image_list_path",
        &list,
        "--ImageReader.single_camera",
        "1",
        "--SiftExtraction.use_gpu",
        "0",
        "--SiftExtraction.max_num_features",
        &max,
    ];
    if let Some(mask_dir) = &mask_dir {
        extract.extend(["--ImageReader.mask_path", mask_dir]);
    }
    run_colmap(
        options,
        "feature_extractor",
        &extract,
        &dir.join("feature_extractor.log"),
        &bar,
    )?;
    bar.set_message("matches");
    let mut args = vec!["--database_path", &db, "--SiftMatching.use_gpu", "0"];
    let step = match options.matching_for(count) {
        Matching::Retrieval if options.colmap_retrieves(count) => "matches_importer",
        Matching::Exhaustive | Matching::Retrieval => "exhaustive_matcher",
        Matching::Sequential => "sequential_matcher",
    };
    let pairs_path = dir.join(PATH_A_PAIRS);
    let pairs_arg = pairs_path.to_string_lossy().to_string();
    if step == "matches_importer" {
        write_retrieval_pairs(&database, photos, &options.colmap_retrieval(), &pairs_path)?;
        args.extend(["--match_list_path", &pairs_arg, "--match_type", "pairs"]);
    }
    run_colmap(options, step, &args, &dir.join(format!("{step}.log")), &bar)?;
    bar.finish_and_clear();
    Ok(database)
}

/// Path A's retrieval pairs, COLMAP's match list, in the features stage's folder.
pub const PATH_A_PAIRS: &str = "pairs.txt";

/// The retrieval pairs of `photos` from the SIFT descriptors in `database`, as COLMAP's match
/// list at `path`.
fn write_retrieval_pairs(
    database: &Path,
    photos: &[(PathBuf, u32, u32)],
    options: &PairOptions,
    path: &Path,
) -> Result<(), FeatureError> {
    let names: Vec<String> = photos
        .iter()
        .map(|(p, _, _)| {
            p.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let db =
        crate::io::colmap_db::ColmapDatabase::open(database).map_err(DbRetrievalError::from)?;
    let pairs = db_retrieval::database_pairs(&db, &names, options)?;
    crate::io::write_atomic(path, db_retrieval::match_list(&names, &pairs).as_bytes())
        .map_err(io_err(path))
}

/// Path F into `dir/database.db`, its report (counts, per-step seconds, options) in
/// `dir/`[`PATH_F_REPORT`].
fn xfeat_extract_and_match(
    images: &Path,
    masks: Option<&Path>,
    dir: &Path,
    count: usize,
    options: &FeatureOptions,
    progress: bool,
) -> Result<PathBuf, FeatureError> {
    let database = fresh_database(dir)?;
    let mut path_f = options.xfeat.clone();
    path_f.pairs.mode = options.matching_for(count).into();
    let report = crate::features::stage::run(images, masks, &database, &path_f, progress)?;
    if report.verified_pairs == 0 {
        eprintln!("warning: path F verified no pair: the mapper has nothing to map");
    }
    let mut value = serde_json::to_value(&report).unwrap_or_default();
    value["options"] = serde_json::to_value(&path_f).unwrap_or_default();
    let json = serde_json::to_vec_pretty(&value).unwrap_or_default();
    let path = dir.join(PATH_F_REPORT);
    crate::io::write_atomic(&path, &json).map_err(io_err(&path))?;
    Ok(database)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_path_matches_its_own_default_pairs() {
        let colmap = FeatureOptions::default();
        assert_eq!(colmap.matching_for(200), Matching::Exhaustive);
        assert_eq!(colmap.matching_for(201), Matching::Sequential);
        let mut xfeat = FeatureOptions {
            extractor: Extractor::Xfeat,
            ..FeatureOptions::default()
        };
        assert_eq!(xfeat.matching_for(5000), Matching::Retrieval);
        xfeat.xfeat.pairs.mode = PairMode::Sequential;
        assert_eq!(xfeat.matching_for(3), Matching::Sequential);
        xfeat.matching = Some(Matching::Exhaustive);
        assert_eq!(xfeat.matching_for(3), Matching::Exhaustive);
    }

    #[test]
    fn the_manifest_hashes_only_the_chosen_paths_options() {
        let colmap = FeatureOptions::default();
        let value = options_in_effect(&colmap);
        // Path A hashes the keys it hashed before path F existed, so its runs are not redone.
        let mut keys: Vec<&String> = value.as_object().unwrap().keys().collect();
        keys.sort();
        assert_eq!(keys, ["colmap", "matching", "max_features"]);
        // Path A's result does not change with path F's options.
        let mut other = colmap.clone();
        other.xfeat.pairs.k = 5;
        other.retrieval_k = 5;
        assert_eq!(options_in_effect(&other), value);
        // Path A's retrieval k counts only where it retrieves.
        let retrieval = FeatureOptions {
            matching: Some(Matching::Retrieval),
            ..colmap.clone()
        };
        assert_eq!(options_in_effect(&retrieval)["retrieval_k"], 20);
        let xfeat = FeatureOptions {
            extractor: Extractor::Xfeat,
            ..FeatureOptions::default()
        };
        let value = options_in_effect(&xfeat);
        assert!(value.get("max_features").is_none() && value.get("retrieval_k").is_none());
        // Not COLMAP's path, nor the matcher that does not run; the weights that do.
        assert!(value.get("colmap").is_none());
        assert!(value["xfeat"].get("min_cossim").is_none());
        assert!(value["xfeat"]["lighterglue"].is_object());
        assert!(value["xfeat"]["weights"].is_string());
        let mut mnn = xfeat.clone();
        mnn.xfeat.matcher = crate::features::stage::Matcher::Mnn;
        assert!(options_in_effect(&mnn)["xfeat"]
            .get("lighterglue")
            .is_none());
        assert_eq!(value["xfeat"]["pairs"]["mode"], "retrieval");
        // `--matching retrieval` is what path F does by default: the same stage.
        let said = FeatureOptions {
            matching: Some(Matching::Retrieval),
            ..xfeat.clone()
        };
        assert_eq!(options_in_effect(&said), value);
        let exhaustive = FeatureOptions {
            matching: Some(Matching::Exhaustive),
            ..xfeat
        };
        assert_eq!(
            options_in_effect(&exhaustive)["xfeat"]["pairs"]["mode"],
            "exhaustive"
        );
    }

    #[test]
    fn colmap_progress_lines_parse() {
        assert_eq!(bracket_progress("Processed file [3/12]"), Some((3, 12)));
        assert_eq!(
            bracket_progress("Matching block [1/2, 2/2] in 0.5s"),
            Some((2, 2))
        );
        assert_eq!(bracket_progress("Feature extraction"), None);
    }
}
