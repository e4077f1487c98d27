//! A directory written all or none: its files go to a temp sibling (`.NAME.PID.tmp`) that
//! replaces the directory only when every file is written. A failed run (a full disk
//! included) leaves the previous directory byte-identical and removes its temp; a killed run
//! leaves the previous directory or the new one, and a stale temp that the next run removes.
//!
//! On Linux the replacement is one `renameat2(RENAME_EXCHANGE)`, so the directory is never
//! missing. Where that is unavailable the previous directory is renamed aside
//! (`.NAME.PID.old`) first; the next run puts it back if a kill left no directory in place.

use std::path::{Path, PathBuf};

/// Why a directory could not be staged or put in place; names the path.
#[derive(Debug, thiserror::Error)]
pub enum StagedDirError {
    #[error(
        "{}: holds {name}, which this command does not write and replacing the directory \
         would delete; move it or choose another output",
        dir.display()
    )]
    ForeignEntry { dir: PathBuf, name: String },
    #[error("{}: is a file, expected a directory", .0.display())]
    NotADirectory(PathBuf),
    #[error("{}: names no directory that can be replaced", .0.display())]
    NoParent(PathBuf),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StagedDirError + '_ {
    move |source| StagedDirError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The temp sibling of an output directory, removed on drop unless committed.
#[derive(Debug)]
pub struct StagedDir {
    dir: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl StagedDir {
    /// Stages a replacement for `dir`. An existing `dir` must hold only entries `owned`
    /// accepts (by file name): anything else is a user's file that the replacement would
    /// delete. What killed runs left beside `dir` is cleaned up first.
    pub fn new(dir: &Path, owned: &dyn Fn(&str) -> bool) -> Result<StagedDir, StagedDirError> {
        let dir = super::resolve_path(dir).map_err(io_err(dir))?;
        if dir.parent().is_none() || dir.file_name().is_none() {
            return Err(StagedDirError::NoParent(dir));
        }
        recover(&dir)?;
        match std::fs::symlink_metadata(&dir) {
            Ok(meta) if !meta.is_dir() => return Err(StagedDirError::NotADirectory(dir)),
            Ok(_) => check_owned(&dir, owned)?,
            Err(_) => {}
        }
        let tmp = super::temp_sibling(&dir);
        if let Some(parent) = dir.parent() {
            std::fs::create_dir_all(parent).map_err(io_err(parent))?;
        }
        crate::sfm::output::remove_path(&tmp).map_err(io_err(&tmp))?;
        std::fs::create_dir(&tmp).map_err(io_err(&tmp))?;
        Ok(StagedDir {
            dir,
            tmp,
            committed: false,
        })
    }

    /// Where the files go until [`commit`](Self::commit).
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// The directory the staged files will be in.
    pub fn final_path(&self) -> &Path {
        &self.dir
    }

    /// Puts the staged directory in place of the previous one (removed).
    pub fn commit(mut self) -> Result<(), StagedDirError> {
        let previous = if std::fs::symlink_metadata(&self.dir).is_err() {
            std::fs::rename(&self.tmp, &self.dir).map_err(io_err(&self.dir))?;
            None
        } else if exchange(&self.tmp, &self.dir).is_ok() {
            Some(self.tmp.clone())
        } else {
            let old = aside(&self.dir);
            std::fs::rename(&self.dir, &old).map_err(io_err(&self.dir))?;
            std::fs::rename(&self.tmp, &self.dir).map_err(io_err(&self.dir))?;
            Some(old)
        };
        self.committed = true;
        match previous {
            Some(p) => crate::sfm::output::remove_path(&p).map_err(io_err(&p)),
            None => Ok(()),
        }
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = crate::sfm::output::remove_path(&self.tmp);
        }
    }
}

fn check_owned(dir: &Path, owned: &dyn Fn(&str) -> bool) -> Result<(), StagedDirError> {
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_file = entry.file_type().is_ok_and(|t| t.is_file());
        if !is_file || !owned(&name) {
            return Err(StagedDirError::ForeignEntry {
                dir: dir.to_path_buf(),
                name,
            });
        }
    }
    Ok(())
}

/// `.NAME.PID.old` beside `dir`.
fn aside(dir: &Path) -> PathBuf {
    let tmp = super::temp_sibling(dir);
    tmp.with_extension("old")
}

/// Removes the temps of dead runs beside `dir`, and puts back a previous directory that a
/// kill between the two renames of the fallback left aside.
fn recover(dir: &Path) -> Result<(), StagedDirError> {
    let (Some(parent), Some(name)) = (dir.parent(), dir.file_name()) else {
        return Ok(());
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(parent) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file.strip_prefix(&prefix) else {
            continue;
        };
        let (pid, old) = match (rest.strip_suffix(".tmp"), rest.strip_suffix(".old")) {
            (Some(pid), _) => (pid, false),
            (_, Some(pid)) => (pid, true),
            _ => continue,
        };
        let Ok(pid) = pid.parse::<u32>() else {
            continue;
        };
        if pid == std::process::id() || super::lock::alive(pid) {
            continue;
        }
        let path = entry.path();
        if old && std::fs::symlink_metadata(dir).is_err() {
            std::fs::rename(&path, dir).map_err(io_err(dir))?;
        } else {
            crate::sfm::output::remove_path(&path).map_err(io_err(&path))?;
        }
    }
    Ok(())
}

/// Swaps two directories in one step (Linux `renameat2`).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| CString::new(p.as_os_str().as_bytes()).map_err(std::io::Error::other);
    let (a, b) = (c(a)?, c(b)?);
    // SAFETY: both are NUL-terminated paths that outlive the call; AT_FDCWD with absolute
    // (resolved) paths; renameat2 only reads them.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    fn png(name: &str) -> bool {
        name.ends_with(".png")
    }

    #[test]
    fn commit_replaces_and_drop_keeps_the_previous_directory() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        // Missing parents are made, as `create_dir_all` would.
        let deep = StagedDir::new(&root.path().join("a/b/out"), &png).unwrap();
        deep.commit().unwrap();
        assert!(root.path().join("a/b/out").is_dir());
        std::fs::remove_dir_all(root.path().join("a")).unwrap();
        let staged = StagedDir::new(&dir, &png).unwrap();
        std::fs::write(staged.path().join("a.png"), b"first").unwrap();
        assert!(!dir.exists());
        staged.commit().unwrap();
        assert_eq!(listing(root.path()), ["out"]);
        assert_eq!(listing(&dir), ["a.png"]);

        // A failed second run: dropped before its commit.
        let staged = StagedDir::new(&dir, &png).unwrap();
        std::fs::write(staged.path().join("b.png"), b"second").unwrap();
        drop(staged);
        assert_eq!(listing(root.path()), ["out"]);
        assert_eq!(listing(&dir), ["a.png"]);
        assert_eq!(std::fs::read(dir.join("a.png")).unwrap(), b"first");

        let staged = StagedDir::new(&dir, &png).unwrap();
        std::fs::write(staged.path().join("b.png"), b"second").unwrap();
        staged.commit().unwrap();
        assert_eq!(listing(root.path()), ["out"]);
        assert_eq!(listing(&dir), ["b.png"]);
    }

    #[test]
    fn foreign_files_and_files_in_place_of_the_directory_are_refused() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("notes.txt"), b"mine").unwrap();
        let error = StagedDir::new(&dir, &png).unwrap_err().to_string();
        assert!(error.contains("holds notes.txt"), "{error}");
        std::fs::create_dir(dir.join("sub.png")).unwrap();
        std::fs::remove_file(dir.join("notes.txt")).unwrap();
        let error = StagedDir::new(&dir, &png).unwrap_err().to_string();
        assert!(error.contains("holds sub.png"), "{error}");
        let file = root.path().join("file");
        std::fs::write(&file, b"x").unwrap();
        let error = StagedDir::new(&file, &png).unwrap_err().to_string();
        assert!(
            error.ends_with("is a file, expected a directory"),
            "{error}"
        );
        assert_eq!(listing(root.path()), ["file", "out"]);
    }

    #[test]
    fn what_killed_runs_left_is_cleaned_and_an_aside_directory_put_back() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        // Killed after the fallback's first rename: no `out`, the previous one aside.
        std::fs::create_dir(root.path().join(".out.999999999.old")).unwrap();
        std::fs::write(root.path().join(".out.999999999.old/a.png"), b"prev").unwrap();
        std::fs::create_dir(root.path().join(".out.999999998.tmp")).unwrap();
        std::fs::write(root.path().join(".out.999999998.tmp/b.png"), b"half").unwrap();
        std::fs::write(root.path().join(".other.999999999.tmp"), b"not ours").unwrap();
        let staged = StagedDir::new(&dir, &png).unwrap();
        assert_eq!(std::fs::read(dir.join("a.png")).unwrap(), b"prev");
        drop(staged);
        assert_eq!(listing(root.path()), [".other.999999999.tmp", "out"]);
    }
}
