//! `kill -9` of `glomesh train` at chosen points (before its first checkpoint, mid-checkpoint
//! write, mid-step, mid-commit of its results), then the same command with `--resume`: the
//! killed run's directory holds no partial result and either a resumable checkpoint or none
//! (then `--resume` says so in one line, and the plain command starts over), and the resumed
//! run ends with the uninterrupted run's files byte for byte (metrics.json: but for wall times
//! and `resumed_from_step`), its final checkpoint included, and nothing hidden left behind.
//! Training is bit-deterministic on lavapipe with one thread (its float atomics then sum in
//! one order) and a checkpoint restores every bit of the state, so the test asks for identity.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BIN: &str = env!("CARGO_BIN_EXE_glomesh");
/// Steps of the run; a checkpoint every `CHECKPOINT_EVERY` and one at the end.
const STEPS: u32 = 8;
const CHECKPOINT_EVERY: u32 = 2;
/// The run's results, moved into place together at its end.
const RESULTS: [&str; 5] = [
    "splats.ply",
    "sparse",
    "sparse_txt",
    "config.toml",
    "metrics.json",
];

fn train(out: &Path, resume: bool) -> Command {
    let lund = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini");
    // The loss is read back every `log_every` steps; every step here, so that `final_loss`
    // is the last step's in a resumed run too.
    let config = out.with_extension("toml");
    std::fs::write(&config, "[train]\nlog_every = 1\n").unwrap();
    let mut command = Command::new(BIN);
    command
        .env("LP_NUM_THREADS", "1")
        .arg("train")
        .arg("--config")
        .arg(config)
        .arg("--model")
        .arg(lund.join("sparse/0"))
        .arg("--images")
        .arg(lund.join("images"))
        .arg("--output")
        .arg(out)
        .args(["--steps", &STEPS.to_string()])
        .args(["--downscale", "4", "--eval-every", "0"])
        .args(["--checkpoint-every", &CHECKPOINT_EVERY.to_string()]);
    if resume {
        command.arg("--resume");
    }
    command
}

/// Where a run is killed.
#[derive(Clone, Copy, Debug)]
enum Point {
    /// This long after the start (before the first checkpoint, or anywhere).
    After(Duration),
    /// As soon as the n-th checkpoint's temp file (`.latest.ckpt.PID.tmp`) appears.
    CheckpointWrite(u32),
    /// This long after the n-th checkpoint was renamed into place: mid-step.
    AfterCheckpoint(u32, Duration),
    /// As soon as the results' staging or commit journal appears.
    Commit,
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// Polls `out` until `point` is reached, then kills the child; false when the run ended first.
fn kill_at(child: &mut Child, out: &Path, point: Point) -> bool {
    let start = Instant::now();
    let checkpoints = out.join("checkpoints");
    let (mut writing, mut started, mut finished) = (false, 0, 0);
    let mut since: Option<Instant> = None;
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        let now_writing = names(&checkpoints).iter().any(|n| n.ends_with(".tmp"));
        started += u32::from(now_writing && !writing);
        finished += u32::from(!now_writing && writing);
        writing = now_writing;
        let reached = match point {
            Point::After(d) => start.elapsed() >= d,
            Point::CheckpointWrite(n) => started >= n && writing,
            Point::AfterCheckpoint(n, d) => {
                if finished >= n && since.is_none() {
                    since = Some(Instant::now());
                }
                since.is_some_and(|s| s.elapsed() >= d)
            }
            Point::Commit => names(out)
                .iter()
                .any(|n| n == ".glomesh-commit.json" || n.starts_with(".splats.ply.")),
        };
        if reached {
            child.kill().unwrap();
            child.wait().unwrap();
            return true;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}

/// Bytes of a result file, metrics.json without wall times and `resumed_from_step`. A run
/// resumed from its final checkpoint takes no step, and the checkpoint does not keep the last
/// step's loss: its `final_loss` is null, so `without_final_loss` leaves that out too.
fn comparable(path: &Path, bytes: Vec<u8>, without_final_loss: bool) -> Vec<u8> {
    if path.file_name().is_some_and(|n| n == "metrics.json") {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        strip(&mut v);
        if without_final_loss {
            v.as_object_mut().unwrap().remove("final_loss");
        }
        return serde_json::to_vec(&v).unwrap();
    }
    bytes
}

fn strip(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            map.retain(|k, _| {
                !(k.contains("seconds")
                    || k.contains("rss")
                    || k.contains("per_second")
                    || k == "phases"
                    || k == "resumed_from_step")
            });
            map.values_mut().for_each(strip);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

/// Every file under `dir` (relative path, comparable bytes), hidden ones included.
fn tree(dir: &Path, without_final_loss: bool) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let w = without_final_loss;
    fn walk(root: &Path, dir: &Path, w: bool, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for name in names(dir) {
            let path = dir.join(&name);
            let rel = path.strip_prefix(root).unwrap().to_path_buf();
            if path.is_dir() {
                out.push((rel, Vec::new()));
                walk(root, &path, w, out);
            } else {
                let bytes = comparable(&path, std::fs::read(&path).unwrap(), w);
                out.push((rel, bytes));
            }
        }
    }
    walk(dir, dir, w, &mut out);
    out
}

fn result_tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    tree(dir, false)
        .into_iter()
        .filter(|(p, _)| RESULTS.iter().any(|r| p.starts_with(r)))
        .collect()
}

/// What a kill left, checked: no result or the whole reference result (a commit cut half-way
/// keeps its journal for the next run), never a part.
fn check_leftover(out: &Path, reference: &Path, point: Point) {
    let left = result_tree(out);
    let journal = out.join(".glomesh-commit.json").exists();
    assert!(
        left.is_empty() || journal || left == result_tree(reference),
        "killed at {point:?}: a partial result {:?}",
        left.iter().map(|(p, _)| p).collect::<Vec<_>>()
    );
}

fn run(mut command: Command) -> std::process::Output {
    command.stdout(Stdio::null()).output().unwrap()
}

/// Resumes (or, without a checkpoint, checks the refusal and starts over) and compares.
fn resume_and_compare(out: &Path, reference: &Path, point: Point) {
    let has_checkpoint = out.join("checkpoints/latest.ckpt").is_file();
    let resumed = run(train(out, true));
    let stderr = String::from_utf8_lossy(&resumed.stderr).into_owned();
    if has_checkpoint {
        assert!(
            resumed.status.success(),
            "{point:?}: resume failed: {stderr}"
        );
    } else {
        assert_eq!(resumed.status.code(), Some(1), "{point:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{point:?}: {stderr}");
        assert!(
            stderr.starts_with("error: --resume: no checkpoint at"),
            "{stderr}"
        );
        let fresh = run(train(out, false));
        let stderr = String::from_utf8_lossy(&fresh.stderr);
        assert!(fresh.status.success(), "{point:?}: rerun failed: {stderr}");
    }
    let metrics = std::fs::read(out.join("metrics.json")).unwrap();
    let metrics: serde_json::Value = serde_json::from_slice(&metrics).unwrap();
    let from_end = metrics["resumed_from_step"] == STEPS;
    if from_end {
        assert!(metrics["final_loss"].is_null(), "{point:?}: {metrics}");
    }
    let got = tree(out, from_end);
    let want = tree(reference, from_end);
    let differ: Vec<_> = got
        .iter()
        .filter(|entry| !want.contains(entry))
        .chain(want.iter().filter(|entry| !got.contains(entry)))
        .map(|(p, _)| p.display().to_string())
        .collect();
    assert!(
        differ.is_empty(),
        "killed at {point:?}, then resumed (checkpoint: {has_checkpoint}): {differ:?} differ \
         from the uninterrupted run"
    );
}

#[test]
fn train_killed_mid_step_checkpoint_or_commit_resumes_to_the_uninterrupted_result() {
    let scratch = tempfile::tempdir().unwrap();
    let reference = scratch.path().join("reference");
    let start = Instant::now();
    let out = run(train(&reference, false));
    let wall = start.elapsed();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let writes = STEPS / CHECKPOINT_EVERY; // the last one is the end's
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let mut points = vec![Point::Commit];
    for _ in 0..2 {
        points.push(Point::After(wall.mul_f64(rng.gen_range(0.1..0.5))));
    }
    for n in 1..=writes {
        points.push(Point::CheckpointWrite(n));
    }
    // A step takes tens of ms here: the kill lands in one of the next two steps.
    for n in 1..writes {
        points.push(Point::AfterCheckpoint(
            n,
            Duration::from_millis(rng.gen_range(1..60)),
        ));
    }
    let (mut killed, mut mid_write, mut with_checkpoint) = (0, 0, 0);
    for (k, &point) in points.iter().enumerate() {
        let out = scratch.path().join(format!("run-{k}"));
        let mut child = train(&out, false)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        if kill_at(&mut child, &out, point) {
            killed += 1;
        }
        let checkpoint_temps = names(&out.join("checkpoints"))
            .iter()
            .filter(|n| n.starts_with(".latest.ckpt.") && n.ends_with(".tmp"))
            .count();
        mid_write += usize::from(checkpoint_temps > 0);
        with_checkpoint += usize::from(out.join("checkpoints/latest.ckpt").is_file());
        check_leftover(&out, &reference, point);
        resume_and_compare(&out, &reference, point);
    }
    println!(
        "train: {} kill points within {wall:?}: {killed} killed, {mid_write} mid checkpoint \
         write (temp left), {with_checkpoint} with a checkpoint to resume",
        points.len()
    );
    assert!(killed >= points.len() - 2, "only {killed} runs were killed");
    assert!(mid_write >= 1, "no kill landed in a checkpoint write");
}
