//! A stage's `manifest.json`: the hash of what it was made from (the previous stage's hash and
//! its own options), the options themselves, and its wall time. Written last, atomically, so a
//! stage without a manifest did not finish. It lists the stage's files (path, size, FNV-1a hash),
//! so a stage whose files are gone or changed is redone, not trusted. A stage writes `started`
//! (its inputs' hash) before it begins: a stage killed half-way resumes only if it is the same
//! stage of the same options; otherwise it starts from an empty directory.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

const FILE: &str = "manifest.json";
const STARTED: &str = "started";
/// Files above this are checked by size only (hashing a big checkpoint at every rerun costs more
/// than it guards).
const HASHED_BYTES: u64 = 64 << 20;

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
    /// The photos' folder (absolute where it resolves; `glomesh report` finds them here).
    #[serde(default)]
    pub images: Option<PathBuf>,
    /// The stage's files, relative to its directory, sorted.
    #[serde(default)]
    pub outputs: Vec<OutputFile>,
}

/// One file a stage made.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputFile {
    pub path: PathBuf,
    pub bytes: u64,
    /// FNV-1a of the contents, hex; `None` above [`HASHED_BYTES`].
    pub fnv: Option<String>,
}

impl OutputFile {
    fn of(dir: &Path, relative: &Path) -> std::io::Result<Self> {
        let path = dir.join(relative);
        let bytes = std::fs::metadata(&path)?.len();
        let fnv = if bytes <= HASHED_BYTES {
            Some(format!("{:016x}", fnv(&std::fs::read(&path)?, FNV_SEED)))
        } else {
            None
        };
        Ok(Self {
            path: relative.to_path_buf(),
            bytes,
            fnv,
        })
    }
}

const FNV_SEED: u64 = 0xcbf2_9ce4_8422_2325;

/// The manifest, the start marker, and SQLite's journal files (a reader's connection makes and
/// removes them) are not the stage's outputs.
fn skipped(path: &Path) -> bool {
    let name = path.to_string_lossy();
    path == Path::new(FILE)
        || path == Path::new(STARTED)
        || name.ends_with("-wal")
        || name.ends_with("-shm")
        || name.ends_with("-journal")
}

/// Every file under `dir` but the manifest and the start marker, relative, sorted.
fn list_files(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut pending = vec![PathBuf::new()];
    while let Some(relative) = pending.pop() {
        for entry in std::fs::read_dir(dir.join(&relative))? {
            let entry = entry?;
            let path = relative.join(entry.file_name());
            if entry.file_type()?.is_dir() {
                pending.push(path);
            } else if !skipped(&path) {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn fnv(bytes: &[u8], seed: u64) -> u64 {
    bytes.iter().fold(seed, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The hash of the photo list: names, byte sizes and modification times (not the pixels: a
/// changed photo changes its size or time).
pub fn photo_list_hash(photos: &[(PathBuf, u32, u32)]) -> u64 {
    let mut h = FNV_SEED;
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

/// The mask files in `dir` (names, sizes, modification times; sorted), so that a changed mask
/// redoes the features stage.
pub fn mask_list_hash(dir: &Path) -> u64 {
    let mut files: Vec<(PathBuf, u32, u32)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| (e.path(), 0, 0)))
        .filter(|(p, _, _)| p.is_file())
        .collect();
    files.sort();
    photo_list_hash(&files)
}

/// The next link of the chain: `previous` and this stage's options.
pub fn chain_hash(previous: u64, options: &serde_json::Value) -> u64 {
    fnv(
        options.to_string().as_bytes(),
        previous ^ 0x9e37_79b9_7f4a_7c15,
    )
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ManifestError + '_ {
    move |source| ManifestError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl Manifest {
    /// The manifest of the finished stage in `dir`: lists (and hashes) its files.
    pub fn new(
        dir: &Path,
        stage: &str,
        inputs: u64,
        options: &serde_json::Value,
        seconds: f64,
        images: &Path,
    ) -> Result<Self, ManifestError> {
        let outputs = list_files(dir)
            .and_then(|files| files.iter().map(|f| OutputFile::of(dir, f)).collect())
            .map_err(io_err(dir))?;
        Ok(Self {
            stage: stage.to_string(),
            inputs: format!("{inputs:016x}"),
            options: options.clone(),
            seconds,
            glomesh_version: env!("CARGO_PKG_VERSION").to_string(),
            images: Some(std::fs::canonicalize(images).unwrap_or_else(|_| images.to_path_buf())),
            outputs,
        })
    }

    /// Whether every file the manifest lists is in `dir` with its size and hash.
    pub fn outputs_intact(&self, dir: &Path) -> bool {
        self.outputs.iter().all(|listed| {
            let path = dir.join(&listed.path);
            match std::fs::metadata(&path) {
                Ok(meta) if meta.len() == listed.bytes => {
                    listed.fnv.is_none()
                        || OutputFile::of(dir, &listed.path).is_ok_and(|now| now == *listed)
                }
                _ => false,
            }
        })
    }

    /// Marks `dir` as the stage of `inputs`, begun.
    pub fn mark_started(dir: &Path, inputs: u64) -> Result<(), ManifestError> {
        let path = dir.join(STARTED);
        crate::io::write_atomic(&path, format!("{inputs:016x}\n").as_bytes()).map_err(io_err(&path))
    }

    /// Whether `dir` holds a begun stage of `inputs` (whose files a resume may use).
    pub fn started_with(dir: &Path, inputs: u64) -> bool {
        std::fs::read_to_string(dir.join(STARTED))
            .is_ok_and(|text| text.trim() == format!("{inputs:016x}"))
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
