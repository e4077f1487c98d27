//! The corpus's runner: a case is one run of the `glomesh` binary with what its one error line
//! must say and which outputs must keep their bytes. Cases run on a small thread pool (each is
//! its own process), failures are collected and reported together.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Command-line arguments from paths and strings alike.
#[macro_export]
macro_rules! args {
    ($($a:expr),* $(,)?) => {
        vec![$(std::ffi::OsString::from(AsRef::<std::ffi::OsStr>::as_ref(&$a))),*]
    };
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn lund() -> PathBuf {
    root().join("fixtures/lund-mini")
}

/// How the run must end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    /// Exit status 1 and exactly one stderr line `error: ...`.
    Failure,
    /// clap's usage error: status 2, the first line `error: ...` (clap adds usage lines).
    Usage,
}

/// One run of the binary and what its one error line must say.
pub struct Case {
    pub name: String,
    pub args: Vec<OsString>,
    /// Substrings of the error line: the file (or option) and the problem.
    pub expect: Vec<String>,
    /// Files or directories that must hold the same bytes after the run.
    pub keep: Vec<PathBuf>,
    pub exit: Exit,
    /// Runs under `ulimit -v` (KiB): a header count that sized an allocation would abort.
    pub vm_limit_kib: Option<u64>,
    /// A known failure left to another module's owner: the case is listed, not run (set
    /// `GLOMESH_CORPUS_SKIPPED=1` to run it anyway).
    pub skip: Option<&'static str>,
}

impl Case {
    pub fn new(name: impl Into<String>, args: Vec<OsString>, expect: &[&str]) -> Self {
        Case {
            name: name.into(),
            args,
            expect: expect.iter().map(|s| s.to_string()).collect(),
            keep: Vec::new(),
            exit: Exit::Failure,
            vm_limit_kib: None,
            skip: None,
        }
    }

    pub fn keep(mut self, path: &Path) -> Self {
        self.keep.push(path.to_path_buf());
        self
    }

    pub fn usage(mut self) -> Self {
        self.exit = Exit::Usage;
        self
    }

    pub fn vm_limit(mut self, kib: u64) -> Self {
        self.vm_limit_kib = Some(kib);
        self
    }

    /// A case that waits for a fix elsewhere (none does now; `GLOMESH_CORPUS_SKIPPED=1` runs them).
    #[allow(dead_code)]
    pub fn skip(mut self, reason: &'static str) -> Self {
        self.skip = Some(reason);
        self
    }

    /// The subcommand the case exercises.
    pub fn subcommand(&self) -> String {
        self.args
            .first()
            .map(|a| a.to_string_lossy().into_owned())
            .unwrap_or_default()
    }
}

/// Every file under `path` (or `path` itself) with its bytes; hidden temp files included, so a
/// leftover `.NAME.PID.tmp` counts as a change.
pub fn snapshot(path: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    if path.is_dir() {
        for entry in std::fs::read_dir(path).unwrap() {
            out.extend(snapshot(&entry.unwrap().path()));
        }
        out.entry(path.to_path_buf()).or_default();
    } else if path.exists() {
        out.insert(path.to_path_buf(), std::fs::read(path).unwrap());
    }
    out
}

fn run(case: &Case) -> Output {
    let bin = env!("CARGO_BIN_EXE_glomesh");
    let mut command = match case.vm_limit_kib {
        Some(kib) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
                .arg(bin);
            c
        }
        None => Command::new(bin),
    };
    command.args(&case.args).output().expect("run glomesh")
}

/// What is wrong with the outcome of `case`, if anything, and its stderr.
fn check(case: &Case) -> (Option<String>, String) {
    let before: Vec<_> = case.keep.iter().map(|p| snapshot(p)).collect();
    assert!(
        before.iter().all(|s| !s.is_empty()),
        "{}: nothing to keep",
        case.name
    );
    let out = run(case);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let mut problems = Vec::new();
    let wanted = match case.exit {
        Exit::Failure => 1,
        Exit::Usage => 2,
    };
    match (out.status.code(), out.status.signal()) {
        (_, Some(signal)) => problems.push(format!("killed by signal {signal}")),
        (Some(code), _) if code != wanted => problems.push(format!("exit status {code}")),
        _ => {}
    }
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    if case.exit == Exit::Failure && lines.len() != 1 {
        problems.push(format!("{} stderr lines", lines.len()));
    }
    let line = lines.first().copied().unwrap_or("");
    // clap's usage errors put the argument on a later line, and a bare `glomesh` prints help.
    let said = match case.exit {
        Exit::Failure => line,
        Exit::Usage => stderr.as_str(),
    };
    if case.exit == Exit::Failure && !line.starts_with("error: ") {
        problems.push("no `error: ` line".into());
    }
    for what in &case.expect {
        if !said.contains(what.as_str()) {
            problems.push(format!("does not say {what:?}"));
        }
    }
    // Debug dumps of error structs or options ("Kind { .. }", "Some(..)") are not messages.
    if stderr.contains("panicked") || line.contains(" { ") || line.contains("Some(") {
        problems.push("panic or Debug dump".into());
    }
    for (path, was) in case.keep.iter().zip(&before) {
        if snapshot(path) != *was {
            problems.push(format!("{} changed", path.display()));
        }
    }
    let report = (!problems.is_empty()).then(|| {
        format!(
            "{}: {}\n    args: {:?}\n    stderr: {}",
            case.name,
            problems.join("; "),
            case.args,
            stderr.trim()
        )
    });
    (report, line.to_string())
}

/// Runs `cases` on a few threads; panics listing every failure. With `GLOMESH_CORPUS_PRINT=1`
/// each case's error line is printed (to review messages).
pub fn run_cases(cases: &[Case]) {
    let run_skipped = std::env::var_os("GLOMESH_CORPUS_SKIPPED").is_some();
    let print = std::env::var_os("GLOMESH_CORPUS_PRINT").is_some();
    let todo: Vec<&Case> = cases
        .iter()
        .filter(|c| c.skip.is_none() || run_skipped)
        .collect();
    for c in cases.iter().filter(|c| c.skip.is_some() && !run_skipped) {
        println!("skipped: {}: {}", c.name, c.skip.unwrap_or_default());
    }
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get().clamp(2, 8));
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = todo.get(k) else { break };
                let (failure, line) = check(case);
                if print {
                    println!("{:>44}  {line}", case.name);
                }
                if let Some(f) = failure {
                    failures.lock().unwrap().push(f);
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        todo.len(),
        failures.join("\n")
    );
}

/// Cases per subcommand, for the report and the coverage check.
pub fn count_by_subcommand(cases: &[Case]) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for c in cases {
        *counts.entry(c.subcommand()).or_insert(0) += 1;
    }
    counts
}

/// Scratch space for the bad inputs of one group of cases.
pub struct Scratch {
    dir: tempfile::TempDir,
    outputs: AtomicUsize,
}

impl Default for Scratch {
    fn default() -> Self {
        Scratch {
            dir: tempfile::tempdir().unwrap(),
            outputs: AtomicUsize::new(0),
        }
    }
}

impl Scratch {
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// A fresh directory holding one file, standing for an earlier run's output (one per case:
    /// cases run in parallel and a lock or temp file of one must not show in another's).
    pub fn out(&self) -> PathBuf {
        let k = self.outputs.fetch_add(1, Ordering::Relaxed);
        let dir = self.path(&format!("out-{k}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("earlier.txt"), b"an earlier run's output\n").unwrap();
        dir
    }

    pub fn file(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let path = self.path(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        std::fs::write(&path, bytes).unwrap();
        path
    }

    /// A copy of directory `from` (flat) at `name`, each file passed through `edit`.
    pub fn copy_dir(
        &self,
        name: &str,
        from: &Path,
        mut edit: impl FnMut(&str, Vec<u8>) -> Vec<u8>,
    ) -> PathBuf {
        let to = self.path(name);
        std::fs::create_dir_all(&to).unwrap();
        for entry in std::fs::read_dir(from).unwrap() {
            let entry = entry.unwrap();
            let file = entry.file_name().to_string_lossy().into_owned();
            let bytes = std::fs::read(entry.path()).unwrap();
            std::fs::write(to.join(&file), edit(&file, bytes)).unwrap();
        }
        to
    }
}

/// `bytes` with `at..at + with.len()` overwritten.
pub fn patch(mut bytes: Vec<u8>, at: usize, with: &[u8]) -> Vec<u8> {
    bytes[at..at + with.len()].copy_from_slice(with);
    bytes
}

/// `n` reproducible pseudo-random bytes (xorshift64*), for garbage inputs.
pub fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    (0..n)
        .map(|_| {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 56) as u8
        })
        .collect()
}
