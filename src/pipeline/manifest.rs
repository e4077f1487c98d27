//! A stage's `manifest.json`: the hash of what it was made from (the previous stage's hash and
//! its own options), the options themselves, and its wall time. Written last, atomically, so a
//! stage without a manifest did not finish.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

const FILE: &str = "manifest.json";

#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub stage: String,
    /// FNV-1a chain over the photos (names, sizes, modification times) and every stage's options
    /// up to this one, hex.
    pub inputs: String,
    pub options: serde_json::Value,
    pub seconds: f64,
    pub glomesh_version: String,
}

fn fnv(bytes: &[u8], seed: u64) -> u64 {
    bytes.iter().fold(seed, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The hash of the photo list: names, byte sizes and modification times (not the pixels: a
/// changed photo changes its size or time).
pub fn photo_list_hash(photos: &[(PathBuf, u32, u32)]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325;
    for (path, w, h_px) in photos {
        let meta = std::fs::metadata(path).ok();
        let size = meta.as_ref().map_or(0, |m| m.len());
        let mtime = meta
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        let name = path.file_name().map(|n| n.to_string_lossy().to_string());
        let line = format!("{}|{size}|{mtime}|{w}x{h_px}\n", name.unwrap_or_default());
        h = fnv(line.as_bytes(), h);
    }
    h
}

/// The next link of the chain: `previous` and this stage's options.
pub fn chain_hash(previous: u64, options: &serde_json::Value) -> u64 {
    fnv(
        options.to_string().as_bytes(),
        previous ^ 0x9e37_79b9_7f4a_7c15,
    )
}

impl Manifest {
    pub fn new(stage: &str, inputs: u64, options: &serde_json::Value, seconds: f64) -> Self {
        Self {
            stage: stage.to_string(),
            inputs: format!("{inputs:016x}"),
            options: options.clone(),
            seconds,
            glomesh_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }

    /// The manifest in `dir`, if there is a readable one.
    pub fn read(dir: &Path) -> Option<Self> {
        serde_json::from_slice(&std::fs::read(dir.join(FILE)).ok()?).ok()
    }

    pub fn matches(&self, inputs: u64) -> bool {
        self.inputs == format!("{inputs:016x}")
    }

    pub fn write(&self, dir: &Path) -> Result<(), ManifestError> {
        let path = dir.join(FILE);
        let bytes = serde_json::to_vec_pretty(self).unwrap_or_default();
        crate::io::write_atomic(&path, &bytes).map_err(|source| ManifestError::Io { path, source })
    }

    /// Removes `dir`'s manifest (the stage is about to be redone).
    pub fn remove(dir: &Path) -> Result<(), ManifestError> {
        let path = dir.join(FILE);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(ManifestError::Io { path, source: e })
            }
            _ => Ok(()),
        }
    }
}
