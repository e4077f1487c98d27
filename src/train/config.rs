//! [`TrainConfig`]: every option of `glomesh train` in one serde struct (the stages' option
//! structs, each with its documented defaults), read from and written as TOML. The CLI's flags
//! take their defaults from [`TrainConfig::default`] and override a `--config` file; a run writes
//! the config it used to `RUN/config.toml`, and `--dump-config` prints it.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::trainer::TrainOptions;
use super::views::ViewOptions;
use crate::splat::init::InitOptions;

/// Every option of a training run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The trainer: steps, seed, render, loss, Adam, MCMC, joint BA, poses, split, pre-BA.
    pub train: TrainOptions,
    /// Training views: downscale and background.
    pub views: ViewOptions,
    /// The Gaussians made from the SfM points.
    pub init: InitOptions,
}

/// A config file that cannot be read or parsed, naming the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Parse {
        path: std::path::PathBuf,
        message: String,
    },
    #[error("the config cannot be written as TOML: {0}")]
    Write(String),
}

impl TrainConfig {
    /// Parses a TOML config; keys it leaves out keep their defaults, unknown keys are errors.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string().trim_end().replace('\n', " "))
    }

    /// Reads a TOML config file.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text).map_err(|message| ConfigError::Parse {
            path: path.to_path_buf(),
            message,
        })
    }

    /// The config as TOML (every key, defaults included).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::Write(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_keeps_every_default() {
        let defaults = TrainConfig::default();
        let text = defaults.to_toml().unwrap();
        assert!(text.contains("[train.mcmc]") && text.contains("cap_max = 300000"));
        assert_eq!(TrainConfig::from_toml(&text).unwrap(), defaults);
    }

    #[test]
    fn a_partial_file_keeps_the_rest_and_an_unknown_key_is_named() {
        let config =
            TrainConfig::from_toml("[train]\nsteps = 7\n[train.mcmc]\ncap_max = 9\n").unwrap();
        assert_eq!(config.train.steps, 7);
        assert_eq!(config.train.mcmc.cap_max, 9);
        assert_eq!(config.train.loss, TrainConfig::default().train.loss);
        let err = TrainConfig::from_toml("[train.mcmc]\ncap_maxx = 9\n").unwrap_err();
        assert!(err.contains("cap_maxx"), "{err}");
    }
}
