//! `kill -9` at seeded random points of `glomesh sfm` (fixtures/lund-mini) and `glomesh quality
//! --html`: afterwards the outputs hold the previous complete result (byte-identical) or the
//! new one, never a mix or a part; a commit cut half-way is recorded in a journal that the next
//! run completes; a rerun ends with exactly the result of an uninterrupted run and leaves no
//! temp file. `train` gets the same test (its checkpoint may be newer than its results).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BIN: &str = env!("CARGO_BIN_EXE_glomesh");

fn lund() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

/// Visible files under `dir` (relative path → bytes); names starting with `.` (the lock, temps,
/// the commit journal) are listed apart.
fn contents(dir: &Path) -> (BTreeMap<PathBuf, Vec<u8>>, Vec<String>) {
    let mut files = BTreeMap::new();
    let mut hidden = Vec::new();
    fn walk(
        root: &Path,
        dir: &Path,
        files: &mut BTreeMap<PathBuf, Vec<u8>>,
        hidden: &mut Vec<String>,
    ) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let path = entry.path();
            if name.starts_with('.') {
                hidden.push(name);
            } else if name == "checkpoints" && dir == root {
                // A killed `train` may leave a newer checkpoint than its results: that is the
                // resumable state, not a result; the results beside it are compared.
                continue;
            } else if path.is_dir() {
                files.insert(path.strip_prefix(root).unwrap().to_path_buf(), Vec::new());
                walk(root, &path, files, hidden);
            } else {
                let bytes = std::fs::read(&path).unwrap_or_default();
                files.insert(path.strip_prefix(root).unwrap().to_path_buf(), bytes);
            }
        }
    }
    walk(dir, dir, &mut files, &mut hidden);
    (files, hidden)
}

/// `sfm.json` and `metrics.json` hold wall times; everything else must match to the byte.
fn without_times(path: &Path, bytes: &[u8]) -> Vec<u8> {
    if path.extension().is_some_and(|e| e == "json") {
        if let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) {
            strip(&mut v);
            return serde_json::to_vec(&v).unwrap();
        }
    }
    bytes.to_vec()
}

fn strip(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            map.retain(|k, _| {
                // `phases` holds train's wall time per phase.
                !(k.contains("seconds")
                    || k.contains("rss")
                    || k.contains("per_second")
                    || k == "phases")
            });
            map.values_mut().for_each(strip);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

fn same(a: &BTreeMap<PathBuf, Vec<u8>>, b: &BTreeMap<PathBuf, Vec<u8>>) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|((pa, ba), (pb, bb))| pa == pb && without_times(pa, ba) == without_times(pb, bb))
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(entry.file_name());
        if entry.path().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

fn run_ok(args: &[&std::ffi::OsStr]) -> Duration {
    let start = Instant::now();
    let out = Command::new(BIN).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    start.elapsed()
}

/// What a killed run left: the previous result, the new one, or an interrupted commit.
#[derive(Debug, Default)]
struct Tally {
    previous: usize,
    new: usize,
    journal: usize,
}

/// Kills `args` (with `{out}` replaced by each run's output) at `points` seeded times within
/// the uninterrupted run's duration, checks each leftover and each rerun.
fn kill_test(
    name: &str,
    previous: &Path,
    args: &dyn Fn(&Path) -> Vec<std::ffi::OsString>,
    points: usize,
) -> Tally {
    let scratch = tempfile::tempdir().unwrap();
    let reference = scratch.path().join("reference");
    copy_tree(previous, &reference);
    let a: Vec<_> = args(&reference);
    let refs: Vec<&std::ffi::OsStr> = a.iter().map(|s| s.as_os_str()).collect();
    let wall = run_ok(&refs);
    let (new, _) = contents(&reference);
    let (old, _) = contents(previous);
    assert!(
        !same(&new, &old),
        "{name}: the previous result must differ from the new one"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let mut tally = Tally::default();
    for k in 0..points {
        let out = scratch.path().join(format!("run-{k}"));
        copy_tree(previous, &out);
        let delay = wall.mul_f64(rng.gen_range(0.0..1.2));
        let mut child = Command::new(BIN)
            .args(args(&out))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(delay);
        let _ = child.kill();
        let _ = child.wait();
        let (files, hidden) = contents(&out);
        if hidden.iter().any(|h| h.starts_with(".glomesh-commit")) {
            tally.journal += 1;
        } else if same(&files, &old) {
            tally.previous += 1;
        } else if same(&files, &new) {
            tally.new += 1;
        } else {
            panic!(
                "{name}: killed after {delay:?} (run {k}), the output is neither the previous \
                 nor the new result: {:?} (hidden: {hidden:?})",
                files.keys().collect::<Vec<_>>()
            );
        }
        let a = args(&out);
        let refs: Vec<&std::ffi::OsStr> = a.iter().map(|s| s.as_os_str()).collect();
        run_ok(&refs);
        let (files, hidden) = contents(&out);
        assert!(
            same(&files, &new),
            "{name}: the rerun after a kill at {delay:?} differs"
        );
        assert!(hidden.is_empty(), "{name}: the rerun left {hidden:?}");
    }
    println!("{name}: {points} kills within {wall:?}: {tally:?}");
    tally
}

#[test]
fn sfm_killed_at_random_points_leaves_old_or_new_and_reruns_exactly() {
    let scratch = tempfile::tempdir().unwrap();
    let previous = scratch.path().join("previous");
    let db = lund().join("database.db");
    // The previous result: another mapper's model, so that old and new differ.
    run_ok(&[
        "sfm".as_ref(),
        "--database".as_ref(),
        db.as_os_str(),
        "--output".as_ref(),
        previous.as_os_str(),
        "--mapper".as_ref(),
        "incremental".as_ref(),
        "--text".as_ref(),
    ]);
    let args = |out: &Path| {
        vec![
            "sfm".into(),
            "--database".into(),
            db.clone().into(),
            "--output".into(),
            out.into(),
            "--text".into(),
        ]
    };
    kill_test("sfm", &previous, &args, 24);
}

#[test]
fn quality_html_killed_at_random_points_leaves_old_or_new() {
    let scratch = tempfile::tempdir().unwrap();
    let previous = scratch.path().join("previous");
    std::fs::create_dir(&previous).unwrap();
    let tet = scratch.path().join("tet.obj");
    std::fs::write(
        &tet,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    let html = previous.join("report.html");
    run_ok(&[
        "quality".as_ref(),
        tet.as_os_str(),
        "--html".as_ref(),
        html.as_os_str(),
    ]);
    let mesh = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/meshes/fandisk.off");
    let args = |out: &Path| {
        vec![
            "quality".into(),
            mesh.clone().into(),
            "--html".into(),
            out.join("report.html").into(),
        ]
    };
    kill_test("quality --html", &previous, &args, 24);
}

/// `train`'s results (splats.ply, sparse/, sparse_txt/, config.toml, metrics.json) are staged and
/// moved into place together. Training is bit-deterministic on lavapipe with one thread (its
/// float atomics then sum in one order), so the rerun must give the uninterrupted run's bytes.
#[test]
fn train_killed_at_random_points_leaves_old_or_new() {
    // Inherited by every glomesh this test starts.
    std::env::set_var("LP_NUM_THREADS", "1");
    let scratch = tempfile::tempdir().unwrap();
    let previous = scratch.path().join("previous");
    let model = lund().join("sparse/0");
    let images = lund().join("images");
    let train = |out: &Path, steps: &str| -> Vec<std::ffi::OsString> {
        vec![
            "train".into(),
            "--model".into(),
            model.clone().into(),
            "--images".into(),
            images.clone().into(),
            "--output".into(),
            out.into(),
            "--steps".into(),
            steps.into(),
            "--downscale".into(),
            "4".into(),
            "--eval-every".into(),
            "0".into(),
            "--checkpoint-every".into(),
            "2".into(),
        ]
    };
    let a = train(&previous, "2");
    let refs: Vec<&std::ffi::OsStr> = a.iter().map(|s| s.as_os_str()).collect();
    run_ok(&refs);
    // Each kill point trains over the previous run: --force says so.
    let again = |out: &Path| {
        let mut a = train(out, "8");
        a.push("--force".into());
        a
    };
    kill_test("train", &previous, &again, 20);
}
