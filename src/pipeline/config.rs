//! [`ReconstructConfig`]: every option of `glomesh reconstruct` in one serde struct, its layering
//! (defaults, then `--quality`, then a `--config` file, then flags), and the checks of the merged
//! result, whatever its source.
//!
//! The file's layout is `glomesh train --dump-config`'s (`[train]`, `[views]`, `[init]`) with
//! `quality`, `[features]` and `[surface]` beside it, so a dumped training config is a
//! reconstruct config as it is. `RUN/config.toml` holds the effective config (the steps and
//! downscale `quality` chose included): passed back with `--config`, it makes the same run.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::features::{Extractor, FeatureOptions, Matching};
use crate::splat::init::InitOptions;
use crate::surface::SurfaceOptions;
use crate::train::config::TrainConfig;
use crate::train::trainer::TrainOptions;
use crate::train::views::ViewOptions;

/// How long and at what size to train (the other options keep their defaults).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// ≈ 200 px images, 2,000 steps: minutes on a laptop CPU (spot-mini: ≈ 0.5% Chamfer).
    Preview,
    /// ≈ 400 px, 3,000 steps.
    Default,
    /// Full size, 7,000 steps.
    High,
}

impl Quality {
    /// (longest image side to train at, steps); 0: full size.
    pub fn size_and_steps(self) -> (u32, u32) {
        match self {
            Self::Preview => (200, 2000),
            Self::Default => (400, 3000),
            Self::High => (0, 7000),
        }
    }

    /// The integer downscale that brings the longest side of `photos` to about the quality's
    /// size (1 at full size).
    pub fn downscale(self, photos: &[(PathBuf, u32, u32)]) -> u32 {
        let (side, _) = self.size_and_steps();
        if side == 0 {
            return 1;
        }
        let longest = photos.iter().map(|p| p.1.max(p.2)).max().unwrap_or(side);
        (longest / side).max(1)
    }
}

/// Everything `reconstruct` takes: one serde struct of the stages' options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReconstructConfig {
    /// The preset that chose `train.steps` and `views.downscale` where neither the config file
    /// nor a flag set them.
    pub quality: Quality,
    pub features: FeatureOptions,
    /// The trainer (`glomesh train`'s `[train]`).
    pub train: TrainOptions,
    /// Training views: downscale and background (`glomesh train`'s `[views]`).
    pub views: ViewOptions,
    /// The Gaussians made from the SfM points (`glomesh train`'s `[init]`).
    pub init: InitOptions,
    /// The mesh stage (`glomesh mesh`'s options).
    pub surface: SurfaceOptions,
}

impl Default for ReconstructConfig {
    fn default() -> Self {
        let train = TrainConfig::default();
        Self {
            quality: Quality::Default,
            features: FeatureOptions::default(),
            train: train.train,
            views: train.views,
            init: train.init,
            surface: SurfaceOptions::default(),
        }
    }
}

/// Which of the options `quality` fills a config file set itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SetInFile {
    pub quality: bool,
    pub steps: bool,
    pub downscale: bool,
}

/// A config file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    #[error(transparent)]
    Toml(#[from] crate::io::toml_file::TomlFileError),
    #[error(
        "{}: [train.{section}] is the old layout; put glomesh train's sections at the top \
         ([train], [views], [init]), as `glomesh train --dump-config` prints them",
        path.display()
    )]
    OldLayout { path: PathBuf, section: String },
}

/// An option whose value parses but cannot be used: `section.field = value: what`.
#[derive(Debug, thiserror::Error)]
#[error("{section}.{field} = {value}: {what}")]
pub struct BadValue {
    pub section: &'static str,
    pub field: &'static str,
    pub value: String,
    pub what: &'static str,
}

impl BadValue {
    /// The same problem named as the command-line flag `--field-name value: what`.
    pub fn as_flag(&self) -> String {
        format!(
            "--{} {}: {}",
            self.field.replace('_', "-"),
            self.value,
            self.what
        )
    }
}

/// `Ok` when `ok`, else the bad value of `[section] field` and why.
pub(crate) fn check(
    ok: bool,
    section: &'static str,
    field: &'static str,
    value: impl ToString,
    what: &'static str,
) -> Result<(), BadValue> {
    if ok {
        Ok(())
    } else {
        Err(BadValue {
            section,
            field,
            value: value.to_string(),
            what,
        })
    }
}

fn finite_non_negative(section: &'static str, field: &'static str, v: f64) -> Result<(), BadValue> {
    let ok = v.is_finite() && v >= 0.0;
    check(ok, section, field, v, "must be a finite number >= 0")
}

/// The checks of the mesh phase's options (`[train.mesh]`): the phase's own
/// ([`MeshLoopOptions::check`](crate::train::mesh_loop::MeshLoopOptions::check)).
fn validate_mesh_phase(m: &crate::train::mesh_loop::MeshLoopOptions) -> Result<(), BadValue> {
    m.check().map_err(|e| BadValue {
        section: "train.mesh",
        field: e.field,
        value: e.value,
        what: e.what,
    })
}

/// The checks of the mesh stage's options (also `glomesh mesh`'s flags).
pub fn validate_surface(s: &SurfaceOptions) -> Result<(), BadValue> {
    let sec = "surface";
    let pivots = s.max_pivots;
    let what = "must be at least 9 (the pivots of one Gaussian) and at most 100000000";
    check(
        (9..=100_000_000).contains(&pivots),
        sec,
        "max_pivots",
        pivots,
        what,
    )?;
    let t = s.truncation;
    let what = "must lie in (0, 1] (a fraction of the camera radius; 0.1 by default)";
    check(
        t.is_finite() && t > 0.0 && t <= 1.0,
        sec,
        "truncation",
        t,
        what,
    )?;
    let a = s.min_alpha;
    let what = "must lie in (0, 1)";
    check(
        a.is_finite() && a > 0.0 && a < 1.0,
        sec,
        "min_alpha",
        a,
        what,
    )?;
    finite_non_negative(sec, "filter_3d", s.filter_3d)?;
    let e = s.simplify_error;
    let what = "must lie in [0, 0.1] (a fraction of the mesh's extent; 0: off)";
    check(
        e.is_finite() && (0.0..=0.1).contains(&e),
        sec,
        "simplify_error",
        e,
        what,
    )?;
    let h = s.fill_holes;
    let what = "must be 0 (none) or at least 3 (a loop has 3 edges or more)";
    check(h == 0 || h >= 3, sec, "fill_holes", h, what)?;
    Ok(())
}

/// The checks `glomesh train` makes of its merged options.
pub fn validate_train(train: &TrainOptions, views: &ViewOptions) -> Result<(), BadValue> {
    let sec = "train";
    check(
        train.steps >= 1,
        sec,
        "steps",
        train.steps,
        "must be at least 1",
    )?;
    let cap = train.mcmc.cap_max;
    let what = "must be at least 1 (the cap on the Gaussian count)";
    check(cap >= 1, "train.mcmc", "cap_max", cap, what)?;
    let pose = &train.pose;
    let f = pose.lr_final_fraction;
    let what = "must lie in [0, 1]";
    check(
        (0.0..=1.0).contains(&f),
        "train.pose",
        "lr_final_fraction",
        f,
        what,
    )?;
    finite_non_negative("train.pose", "lr_rotation", pose.lr_rotation)?;
    finite_non_negative("train.pose", "lr_translation", pose.lr_translation)?;
    finite_non_negative("train.joint_ba", "weight", train.joint_ba.weight)?;
    validate_mesh_phase(&train.mesh)?;
    let d = views.downscale;
    check(d >= 1, "views", "downscale", d, "must be at least 1")?;
    let bg = views.background;
    let what = "must be 3 numbers in [0, 1]";
    let ok = bg.iter().all(|c| (0.0..=1.0).contains(c));
    check(ok, "views", "background", format!("{bg:?}"), what)?;
    Ok(())
}

impl ReconstructConfig {
    /// Reads a config file: the config (keys it leaves out keep their defaults) and which of the
    /// options `quality` fills it set.
    pub fn read(path: &Path) -> Result<(Self, SetInFile), ConfigFileError> {
        let text = crate::io::toml_file::read_text(path)?;
        let table: toml::Table = crate::io::toml_file::parse(path, &text)?;
        let sub = |section: &str| table.get(section).and_then(|v| v.as_table());
        for section in ["train", "views", "init"] {
            if sub("train").is_some_and(|t| t.get(section).is_some_and(|v| v.is_table())) {
                return Err(ConfigFileError::OldLayout {
                    path: path.to_path_buf(),
                    section: section.to_string(),
                });
            }
        }
        let set = SetInFile {
            quality: table.contains_key("quality"),
            steps: sub("train").is_some_and(|t| t.contains_key("steps")),
            downscale: sub("views").is_some_and(|t| t.contains_key("downscale")),
        };
        Ok((crate::io::toml_file::parse(path, &text)?, set))
    }

    /// Fills the steps and downscale from `quality` for `photos`, except those `keep` says
    /// were set.
    pub fn apply_quality(&mut self, photos: &[(PathBuf, u32, u32)], keep: SetInFile) {
        let (_, steps) = self.quality.size_and_steps();
        if !keep.steps {
            self.train.steps = steps;
        }
        if !keep.downscale {
            self.views.downscale = self.quality.downscale(photos);
        }
    }

    /// The defaults with `quality`'s steps and downscale for `photos`.
    pub fn for_photos(quality: Quality, photos: &[(PathBuf, u32, u32)]) -> Self {
        let mut config = Self {
            quality,
            ..Default::default()
        };
        config.apply_quality(photos, SetInFile::default());
        config
    }

    /// Every check of every stage's options.
    pub fn validate(&self) -> Result<(), BadValue> {
        validate_train(&self.train, &self.views)?;
        let max = self.features.max_features;
        check(
            max >= 1,
            "features",
            "max_features",
            max,
            "must be at least 1",
        )?;
        if self.features.extractor == Extractor::Xfeat {
            self.validate_path_f()?;
        } else if self.features.matching == Some(Matching::Retrieval) {
            let k = self.features.retrieval_k;
            let what = "must be at least 1 (0 chooses no pair)";
            check(k >= 1, "features", "retrieval_k", k, what)?;
        }
        validate_surface(&self.surface)
    }

    /// `[features.xfeat]`, checked only when path F runs.
    fn validate_path_f(&self) -> Result<(), BadValue> {
        let pairs = &self.features.xfeat.pairs;
        if let Some(matching) = self.features.matching {
            let mode = Matching::from(pairs.mode);
            let what = "disagrees with [features.xfeat.pairs] mode, path F's pairs: set one";
            let name = format!("{matching:?}").to_lowercase();
            check(matching == mode, "features", "matching", name, what)?;
        }
        self.features.xfeat.check()
    }

    /// The training stage's config.
    pub fn train_config(&self) -> TrainConfig {
        TrainConfig {
            train: self.train.clone(),
            views: self.views.clone(),
            init: self.init.clone(),
        }
    }

    /// The config as TOML (every key).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dumped_training_config_is_a_reconstruct_config() {
        let mut train = TrainConfig::default();
        train.train.steps = 77;
        train.views.downscale = 3;
        let text = train.to_toml().unwrap();
        let config: ReconstructConfig = toml::from_str(&text).unwrap();
        assert_eq!(config.train_config(), train);
        let round: ReconstructConfig = toml::from_str(&config.to_toml()).unwrap();
        assert_eq!(round, config);
    }

    #[test]
    fn quality_fills_only_what_the_file_left_out() {
        let photos = vec![(PathBuf::from("a.png"), 800, 600)];
        let mut config = ReconstructConfig::for_photos(Quality::Preview, &photos);
        assert_eq!((config.train.steps, config.views.downscale), (2000, 4));
        config.train.steps = 5;
        config.quality = Quality::High;
        let keep = SetInFile {
            steps: true,
            ..Default::default()
        };
        config.apply_quality(&photos, keep);
        assert_eq!((config.train.steps, config.views.downscale), (5, 1));
    }

    #[test]
    fn every_stage_is_checked() {
        let mut config = ReconstructConfig::default();
        assert!(config.validate().is_ok());
        config.surface.truncation = 50.0;
        let err = config.validate().unwrap_err();
        assert_eq!(err.field, "truncation");
        assert!(
            err.as_flag().starts_with("--truncation 50: "),
            "{}",
            err.as_flag()
        );
        config.surface.truncation = 0.1;
        config.views.downscale = 0;
        assert!(config
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("views.downscale = 0"));
        config.views.downscale = 1;
        config.features.max_features = 0;
        assert_eq!(config.validate().unwrap_err().field, "max_features");
        // Path F's section: checked when path F runs, its pairs agreeing with `matching`.
        let mut config = ReconstructConfig::default();
        config.features.xfeat.pairs.k = 0;
        assert!(
            config.validate().is_ok(),
            "path A does not read [features.xfeat]"
        );
        config.features.extractor = Extractor::Xfeat;
        let err = config.validate().unwrap_err();
        assert_eq!((err.section, err.field), ("features.xfeat.pairs", "k"));
        config.features.xfeat.pairs.k = 20;
        config.features.xfeat.xfeat.max_image_size = 16;
        assert_eq!(config.validate().unwrap_err().field, "max_image_size");
        config.features.xfeat.xfeat.max_image_size = 3200;
        config.features.matching = Some(Matching::Exhaustive);
        let err = config.validate().unwrap_err();
        assert_eq!((err.section, err.field), ("features", "matching"));
        config.features.xfeat.pairs.mode = crate::features::pairs::PairMode::Exhaustive;
        assert!(config.validate().is_ok());
        // Every section of path F's options, named where the config has it.
        let bad = |edit: &dyn Fn(&mut ReconstructConfig)| {
            let mut c = config.clone();
            edit(&mut c);
            let e = c.validate().unwrap_err();
            (e.section, e.field)
        };
        let pairs = bad(&|c| c.features.xfeat.pairs.vlad_words = 0);
        assert_eq!(pairs, ("features.xfeat.pairs", "vlad_words"));
        let verify = bad(&|c| c.features.xfeat.verify.confidence = 1.0);
        assert_eq!(verify, ("features.xfeat.verify", "confidence"));
        let glue = bad(&|c| c.features.xfeat.lighterglue.filter_threshold = -0.1);
        assert_eq!(glue, ("features.xfeat.lighterglue", "filter_threshold"));
        let mnn = bad(&|c| c.features.xfeat.min_cossim = 2.0);
        assert_eq!(mnn, ("features.xfeat", "min_cossim"));
        // Path A's retrieval k, checked where it retrieves.
        let mut colmap = ReconstructConfig::default();
        colmap.features.retrieval_k = 0;
        assert!(colmap.validate().is_ok());
        colmap.features.matching = Some(Matching::Retrieval);
        let e = colmap.validate().unwrap_err();
        assert_eq!((e.section, e.field), ("features", "retrieval_k"));
        // `[train.mesh]` through the phase's own check, named with its section.
        let mut config = ReconstructConfig::default();
        config.train.mesh.sdf_reset_stop_fraction = 1.5;
        let error = config.validate().unwrap_err();
        assert_eq!(
            (error.section, error.field),
            ("train.mesh", "sdf_reset_stop_fraction")
        );
        assert_eq!(
            error.to_string(),
            "train.mesh.sdf_reset_stop_fraction = 1.5: must lie in [0, 1]"
        );
    }
}
