//! File formats: COLMAP's database and sparse models, images, and the summaries the CLI prints.
//!
//! Every error names the file it came from, so the CLI can print one line `error: <file>: <what>`.

pub mod colmap_db;
pub mod colmap_model;
pub mod exif;
pub mod ground_truth;
pub mod images;
pub mod interrupt;
pub mod lock;
pub mod nerf_transforms;
pub mod staged_dir;
pub mod summary;
pub mod toml_file;

use std::io::Write;
use std::path::{Path, PathBuf};

/// Reads a whole input file. `std::fs::read` reports a directory as "Is a directory (os error
/// 21)", or on some systems reads it as garbage; this says "is a directory, expected a file",
/// so every reader words that case alike. Other errors are the OS's own.
pub fn read_input(path: &Path) -> std::io::Result<Vec<u8>> {
    check_input_file(path)?;
    std::fs::read(path)
}

/// The check of [`read_input`] without reading, for readers that open the file themselves.
/// Besides directories it refuses devices, FIFOs and sockets: `/dev/zero` would be read until
/// memory runs out, a FIFO would block. A missing file is left to the reader's own open.
pub fn check_input_file(path: &Path) -> std::io::Result<()> {
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    if meta.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory, expected a file",
        ));
    }
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "is not a regular file (a device, FIFO or socket), expected a file",
        ));
    }
    Ok(())
}

/// `path` made absolute, `.` and `..` applied (lexically), and symlinks resolved as far as it
/// exists, so that paths that do not exist yet (outputs) compare with ones that do.
pub fn resolve_path(path: &Path) -> std::io::Result<PathBuf> {
    use std::path::Component;
    let mut lexical = PathBuf::new();
    for part in std::env::current_dir()?.join(path).components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir => {
                lexical.pop();
            }
            other => lexical.push(other),
        }
    }
    let mut existing = lexical.as_path();
    let mut rest = Vec::new();
    let mut resolved = loop {
        if let Ok(p) = existing.canonicalize() {
            break p;
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_owned());
                existing = parent;
            }
            _ => break existing.to_path_buf(),
        }
    };
    resolved.extend(rest.iter().rev());
    Ok(resolved)
}

/// True when `path` is `dir` or lies inside it (both resolved with [`resolve_path`]). Writers
/// use it to refuse an output that would overwrite their own input.
pub fn is_same_or_inside(path: &Path, dir: &Path) -> std::io::Result<bool> {
    Ok(resolve_path(path)?.starts_with(resolve_path(dir)?))
}

/// Writes `bytes` to `path` atomically: a temp file in the same directory, then a rename, so a
/// reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    remove_stale_temps(path);
    let tmp = temp_sibling(path);
    let _tracked = interrupt::track(&tmp);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Removes the temp siblings of `path` that killed processes left (`.NAME.PID.tmp` whose PID
/// is not running); best effort, a file that cannot be removed is left.
fn remove_stale_temps(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let pid = file
            .strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(".tmp"))
            .and_then(|pid| pid.parse::<u32>().ok());
        if pid.is_some_and(|pid| pid != std::process::id() && !lock::alive(pid)) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// A temp name next to `path` (same directory, so the rename stays on one file system).
pub fn temp_sibling(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_input_says_directory_plainly() {
        let dir = tempfile::tempdir().unwrap();
        let err = read_input(dir.path()).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::IsADirectory);
        assert_eq!(err.to_string(), "is a directory, expected a file");
        let err = read_input(&dir.path().join("missing")).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::NotFound);
        std::fs::write(dir.path().join("f"), b"x").unwrap();
        assert_eq!(read_input(&dir.path().join("f")).unwrap(), b"x");
    }

    #[test]
    fn same_or_inside_resolves_dots_links_and_missing_tails() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("model");
        std::fs::create_dir(&model).unwrap();
        let inside = |p: &Path| is_same_or_inside(p, &model).unwrap();
        assert!(inside(&model));
        assert!(inside(&model.join(".")));
        assert!(inside(&model.join("new/deeper")));
        assert!(inside(&dir.path().join("other/../model/x")));
        assert!(!inside(&dir.path().join("model2")));
        assert!(!inside(&dir.path().join("model/../out")));
        assert!(!inside(dir.path()));
        std::os::unix::fs::symlink(&model, dir.path().join("link")).unwrap();
        assert!(inside(&dir.path().join("link/out")));
    }
}
