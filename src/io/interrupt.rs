//! Ctrl-C and SIGTERM: the temp files of the writes in flight are removed before the process
//! exits with status 130 (a shell's Ctrl-C), so an interrupted command leaves what was there
//! before and nothing else, as an error does. Writers [`track`] their temp files for
//! as long as they exist; [`install`] sets the handler (`ctrlc`, on its own thread, so it may
//! take the lock a writer takes).

use std::path::{Path, PathBuf};
use std::sync::Mutex;

static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A temp file in flight; dropping it stops the tracking (the file itself is the writer's).
#[must_use = "the file is tracked only while this lives"]
pub struct Tracked(PathBuf);

/// Tracks `tmp` (and an SQLite journal beside it) until the returned guard drops.
pub fn track(tmp: &Path) -> Tracked {
    let mut in_flight = IN_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    in_flight.push(tmp.to_path_buf());
    Tracked(tmp.to_path_buf())
}

impl Drop for Tracked {
    fn drop(&mut self) {
        let mut in_flight = IN_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = in_flight.iter().rposition(|p| *p == self.0) {
            in_flight.swap_remove(i);
        }
    }
}

/// Removes every tracked temp file and its journal; returns how many files went.
pub fn remove_in_flight() -> usize {
    remove_with_journals(&IN_FLIGHT.lock().unwrap_or_else(|e| e.into_inner()))
}

fn remove_with_journals(temps: &[PathBuf]) -> usize {
    let mut removed = 0;
    for tmp in temps {
        let mut journal = tmp.clone().into_os_string();
        journal.push("-journal");
        for path in [tmp.clone(), PathBuf::from(journal)] {
            removed += usize::from(std::fs::remove_file(path).is_ok());
        }
    }
    removed
}

/// Sets the Ctrl-C / SIGTERM handler. Call it once, from `main`.
pub fn install() -> Result<(), ctrlc::Error> {
    ctrlc::set_handler(|| {
        let removed = remove_in_flight();
        eprintln!("interrupted: {removed} temporary file(s) removed, earlier outputs kept");
        std::process::exit(130);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_tracked(tmp: &Path) -> bool {
        let in_flight = IN_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
        in_flight.iter().any(|p| p == tmp)
    }

    #[test]
    fn tracked_while_the_guard_lives_and_removed_with_the_journal() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join(".a.tmp"), dir.path().join(".b.tmp"));
        let kept = track(&b);
        let dropped = track(&a);
        assert!(is_tracked(&a) && is_tracked(&b));
        drop(dropped);
        assert!(!is_tracked(&a) && is_tracked(&b));
        drop(kept);
        assert!(!is_tracked(&b));
        // Not `remove_in_flight`: the other tests' writes are in flight in this process too.
        std::fs::write(&a, b"a").unwrap();
        std::fs::write(dir.path().join(".a.tmp-journal"), b"j").unwrap();
        std::fs::write(&b, b"b").unwrap();
        assert_eq!(remove_with_journals(std::slice::from_ref(&a)), 2);
        assert!(!a.exists() && b.exists());
    }
}
