//! A private `XDG_RUNTIME_DIR` for processes started without one (see [`ensure_runtime_dir`]).

use std::path::{Path, PathBuf};

/// A private runtime directory made for this process; removed when dropped.
pub struct RuntimeDir(PathBuf);

impl Drop for RuntimeDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// When `XDG_RUNTIME_DIR` is unset or not a directory, points it at a fresh private (0700)
/// directory for this process. Why: when wgpu creates its instance, the Vulkan loader and
/// Mesa's drivers (lavapipe included) probe the window-system layers, and libwayland prints
/// `error: XDG_RUNTIME_DIR is invalid or not set in the environment.` on stderr at each probe,
/// although no window is ever opened. On a headless machine or under `sudo`/`env -i`, every
/// GPU command would then print two "error:" lines on success, breaking the rule that stderr
/// carries at most one error line. The XDG base-directory spec asks for a directory owned by the
/// user with mode 0700, which is what this makes (`create` fails on an existing name, so no one
/// else's directory or link is adopted). Called before any thread exists, since changing the
/// environment is not thread-safe.
pub fn ensure_runtime_dir() -> Option<RuntimeDir> {
    if !needs_runtime_dir(std::env::var_os("XDG_RUNTIME_DIR").as_deref()) {
        return None;
    }
    let dir = create_private_dir(&std::env::temp_dir()).ok()?;
    std::env::set_var("XDG_RUNTIME_DIR", &dir.0);
    Some(dir)
}

/// Whether `current` (the variable's value) fails to name a directory.
fn needs_runtime_dir(current: Option<&std::ffi::OsStr>) -> bool {
    !current.is_some_and(|d| Path::new(d).is_dir())
}

/// A new directory under `parent`, mode 0700, unique to this process and moment.
fn create_private_dir(parent: &Path) -> std::io::Result<RuntimeDir> {
    use std::os::unix::fs::DirBuilderExt;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let dir = parent.join(format!("glomesh-runtime-{}-{nanos}", std::process::id()));
    std::fs::DirBuilder::new().mode(0o700).create(&dir)?;
    Ok(RuntimeDir(dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    // The environment itself is left alone here: tests run on threads, and changing a
    // process-wide variable under a running wgpu or Mesa is a data race. tests/bad_input.rs
    // runs the binary without the variable.
    #[test]
    fn only_a_missing_or_non_directory_value_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("file");
        std::fs::write(&file, b"").unwrap();
        assert!(needs_runtime_dir(None));
        assert!(needs_runtime_dir(Some("".as_ref())));
        assert!(needs_runtime_dir(Some("/nonexistent/runtime".as_ref())));
        assert!(needs_runtime_dir(Some(file.as_os_str())));
        assert!(!needs_runtime_dir(Some(dir.path().as_os_str())));
    }

    #[test]
    fn the_directory_is_private_and_removed_on_drop() {
        use std::os::unix::fs::PermissionsExt;
        let parent = tempfile::tempdir().unwrap();
        let guard = create_private_dir(parent.path()).unwrap();
        let dir = guard.0.clone();
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700);
        drop(guard);
        assert!(!dir.exists());
    }
}
