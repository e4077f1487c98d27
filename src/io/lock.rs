//! One run per output directory: a lock file naming the holder's pid.
//!
//! Two `glomesh train` runs started 0.3 s apart into one directory both "succeeded", and the
//! first one's results were gone. The lock makes the second refuse at once, naming the first.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The lock's file name inside the output directory.
pub const LOCK_FILE: &str = ".glomesh.lock";

/// Held while a run writes into its output directory; released (the file removed) on drop. A
/// directory the lock created and the run left empty is removed too, so a failed start leaves
/// nothing behind.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    created_dir: Option<PathBuf>,
}

/// Why the lock was not taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("{}: another glomesh run (pid {pid}) is writing here; wait for it to finish or choose another output", dir.display())]
    Held { dir: PathBuf, pid: u32 },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Whether process `pid` is alive (Linux: its /proc entry exists). Elsewhere every holder counts
/// as alive, and a stale lock has to be removed by hand.
pub(crate) fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

impl OutputLock {
    /// Takes the lock of `dir` (created when missing). A lock left by a process that no longer
    /// runs (a killed run) is taken over.
    pub fn acquire(dir: &Path) -> Result<OutputLock, LockError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| LockError::Io { path, source }
        };
        let created_dir = (!dir.exists()).then(|| dir.to_path_buf());
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(LOCK_FILE);
        // Two tries: the second after removing a stale lock.
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut file) => {
                    write!(file, "{}", std::process::id()).map_err(io(&path))?;
                    return Ok(OutputLock { path, created_dir });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|s| s.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if alive(pid) => {
                            return Err(LockError::Held {
                                dir: dir.to_path_buf(),
                                pid,
                            })
                        }
                        _ => std::fs::remove_file(&path).map_err(io(&path))?,
                    }
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(LockError::Io {
            path,
            source: std::io::Error::other("the lock file reappeared while a stale one was removed"),
        })
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        if let Some(dir) = &self.created_dir {
            // Fails (and keeps the directory) unless it is empty.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_and_a_stale_lock_taken_over() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("run");
        let lock = OutputLock::acquire(&dir).unwrap();
        let error = OutputLock::acquire(&dir).unwrap_err().to_string();
        assert!(
            error.contains(&format!("pid {}", std::process::id())),
            "{error}"
        );
        drop(lock);
        // The directory the lock created and nothing filled is gone.
        assert!(!dir.exists());

        // A lock whose holder is not running (pid 0 has no /proc entry; garbage neither).
        std::fs::create_dir(&dir).unwrap();
        for stale in ["0", "not a pid"] {
            std::fs::write(dir.join(LOCK_FILE), stale).unwrap();
            let lock = OutputLock::acquire(&dir).unwrap();
            drop(lock);
            assert!(!dir.join(LOCK_FILE).exists());
            // An existing directory is kept.
            assert!(dir.exists());
        }
    }
}
