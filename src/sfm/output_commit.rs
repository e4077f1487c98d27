//! Moving staged outputs into place so that a kill at any point leaves either the previous
//! outputs or the new ones. Renames of several entries cannot be one atomic step, so the moves
//! are journaled: the list is written (atomically) before the first rename and removed after
//! the last; a run that finds the journal of a dead process completes the moves before it
//! stages anything ([`recover`]). An entry's previous directory is renamed aside (`.NAME.PID.old`)
//! rather than deleted first, so no entry is ever missing while a journal is absent.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The journal's name, in the directory that holds the outputs.
pub(crate) const JOURNAL: &str = ".glomesh-commit.json";

#[derive(Serialize, Deserialize)]
struct Journal {
    pid: u32,
    /// (staged temp, final path, where the final path's previous directory goes)
    moves: Vec<(PathBuf, PathBuf, PathBuf)>,
}

/// `.NAME.PID.old` beside `path`.
fn aside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.old", std::process::id()))
}

fn journal_of(path: &Path) -> PathBuf {
    path.with_file_name(JOURNAL)
}

/// Writes the journal for `staged` (temp, final) pairs, then moves each into place.
pub(crate) fn commit(staged: &[(PathBuf, PathBuf)]) -> std::io::Result<()> {
    let Some((_, first)) = staged.first() else {
        return Ok(());
    };
    let journal = Journal {
        pid: std::process::id(),
        moves: staged
            .iter()
            .map(|(tmp, path)| (tmp.clone(), path.clone(), aside(path)))
            .collect(),
    };
    let json = serde_json::to_vec(&journal).map_err(std::io::Error::other)?;
    let journal_path = journal_of(first);
    crate::io::write_atomic(&journal_path, &json)?;
    apply(&journal.moves)?;
    std::fs::remove_file(&journal_path)
}

/// The moves, each done only if its temp is still there, so that applying a journal twice
/// (a run killed during recovery) is harmless.
fn apply(moves: &[(PathBuf, PathBuf, PathBuf)]) -> std::io::Result<()> {
    for (tmp, path, old) in moves {
        if std::fs::symlink_metadata(tmp).is_err() {
            continue;
        }
        if path.is_dir() {
            super::output::remove_path(old)?;
            std::fs::rename(path, old)?;
        }
        std::fs::rename(tmp, path)?;
    }
    for (_, _, old) in moves {
        super::output::remove_path(old)?;
    }
    Ok(())
}

/// `.NAME.PID.tmp` / `.NAME.PID.old` of a `name` among `names`, with PID's process gone.
fn stale(file: &str, names: &[&str]) -> bool {
    let Some(rest) = file.strip_prefix('.') else {
        return false;
    };
    let Some(rest) = rest
        .strip_suffix(".tmp")
        .or_else(|| rest.strip_suffix(".old"))
    else {
        return false;
    };
    let Some((name, pid)) = rest.rsplit_once('.') else {
        return false;
    };
    names.contains(&name)
        && pid
            .parse::<u32>()
            .is_ok_and(|pid| pid != std::process::id() && !crate::io::lock::alive(pid))
}

/// Completes the commit a killed run left in `dir` (its journal names a dead process), then
/// removes what killed runs left half-staged for the outputs `names`.
pub(crate) fn recover(dir: &Path, names: &[&str]) -> std::io::Result<()> {
    let journal_path = dir.join(JOURNAL);
    if let Ok(bytes) = std::fs::read(&journal_path) {
        match serde_json::from_slice::<Journal>(&bytes) {
            Ok(j) if j.pid == std::process::id() || crate::io::lock::alive(j.pid) => {}
            Ok(j) => {
                apply(&j.moves)?;
                std::fs::remove_file(&journal_path)?;
            }
            // A journal is written atomically; one that does not parse is not ours to act on.
            Err(_) => {}
        }
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        if stale(&file, names) && !dir.join(JOURNAL).exists() {
            super::output::remove_path(&entry.path())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_journal_left_by_a_dead_process_is_completed() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join("0")).unwrap();
        std::fs::write(d.join("0/cameras.bin"), b"old").unwrap();
        std::fs::write(d.join("sfm.json"), b"old").unwrap();
        std::fs::create_dir(d.join(".0.999999999.tmp")).unwrap();
        std::fs::write(d.join(".0.999999999.tmp/cameras.bin"), b"new").unwrap();
        std::fs::write(d.join(".sfm.json.999999999.tmp"), b"new").unwrap();
        // Killed after moving `0` aside and into place, before sfm.json.
        let moves = vec![
            (
                d.join(".0.999999999.tmp"),
                d.join("0"),
                d.join(".0.999999999.old"),
            ),
            (
                d.join(".sfm.json.999999999.tmp"),
                d.join("sfm.json"),
                d.join(".sfm.json.999999999.old"),
            ),
        ];
        std::fs::rename(d.join("0"), d.join(".0.999999999.old")).unwrap();
        std::fs::rename(d.join(".0.999999999.tmp"), d.join("0")).unwrap();
        let journal = Journal {
            pid: 999_999_999,
            moves,
        };
        std::fs::write(d.join(JOURNAL), serde_json::to_vec(&journal).unwrap()).unwrap();
        recover(d, &["0", "sfm.json"]).unwrap();
        assert_eq!(std::fs::read(d.join("0/cameras.bin")).unwrap(), b"new");
        assert_eq!(std::fs::read(d.join("sfm.json")).unwrap(), b"new");
        let mut left: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["0", "sfm.json"]);
    }

    #[test]
    fn stale_temps_of_dead_runs_are_removed_and_others_kept() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::create_dir(d.join(".0.999999999.tmp")).unwrap();
        std::fs::write(d.join(".sfm.json.999999998.tmp"), b"x").unwrap();
        std::fs::write(d.join(".notes.999999999.tmp"), b"user").unwrap();
        let own = format!(".0.{}.tmp", std::process::id());
        std::fs::create_dir(d.join(&own)).unwrap();
        recover(d, &["0", "sfm.json"]).unwrap();
        assert!(!d.join(".0.999999999.tmp").exists());
        assert!(!d.join(".sfm.json.999999998.tmp").exists());
        assert!(d.join(".notes.999999999.tmp").exists());
        assert!(d.join(own).exists());
    }
}
