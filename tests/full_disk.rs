//! Writes that fail half-way, a file-size limit standing in for a full disk (`ulimit -f` with
//! SIGXFSZ ignored: a write past the limit fails with EFBIG, as one on a full disk fails with
//! ENOSPC, and needs no root or small file system). `train`, `sfm`, `triangulate` and
//! `render` each fail with one line, leave the previous run's outputs byte-identical and no
//! temp file; a `train` that fails before its first checkpoint leaves no directory, and one
//! that fails after it resumes (`--resume`, the limit lifted) to the uninterrupted run's bytes.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_glomesh");

fn lund() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

/// `glomesh ARGS`, with files limited to `blocks` × 512 bytes when given.
fn glomesh(args: &[OsString], blocks: Option<u64>) -> Output {
    let mut command = match blocks {
        Some(blocks) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!(
                    "trap '' XFSZ; ulimit -f {blocks} && exec \"$0\" \"$@\""
                ))
                .arg(BIN);
            c
        }
        None => Command::new(BIN),
    };
    command
        .args(args)
        .env("LP_NUM_THREADS", "1")
        .output()
        .unwrap()
}

fn ok(args: &[OsString]) {
    let out = glomesh(args, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every entry under `dir`, hidden ones included (directories as empty), with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.insert(path.clone(), Vec::new());
            out.extend(snapshot(&path));
        } else {
            out.insert(path.clone(), std::fs::read(&path).unwrap());
        }
    }
    out
}

/// Runs `args` under the limit: one error line saying the file was too large, and `dir`
/// as it was.
fn fails_and_keeps(what: &str, args: &[OsString], blocks: u64, dir: &Path) {
    let before = snapshot(dir);
    let out = glomesh(args, Some(blocks));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{what}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{what}: {stderr}");
    assert!(stderr.contains("File too large"), "{what}: {stderr}");
    let after = snapshot(dir);
    let changed: Vec<_> = before
        .keys()
        .chain(after.keys())
        .filter(|p| before.get(*p) != after.get(*p))
        .collect();
    assert!(changed.is_empty(), "{what}: {changed:?} changed");
}

fn os(parts: &[&dyn AsRef<std::ffi::OsStr>]) -> Vec<OsString> {
    parts.iter().map(|p| p.as_ref().to_owned()).collect()
}

fn train(out: &Path, steps: &str, resume: bool) -> Vec<OsString> {
    let (model, images) = (lund().join("sparse/0"), lund().join("images"));
    let mut args = os(&[
        &"train",
        &"--model",
        &model,
        &"--images",
        &images,
        &"--output",
        &out,
    ]);
    args.extend(os(&[
        &"--steps",
        &steps,
        &"--downscale",
        &"4",
        &"--eval-every",
        &"0",
    ]));
    // A run into a directory that holds one is refused without one of the two.
    args.push(if resume { "--resume" } else { "--force" }.into());
    args
}

/// The checkpoint (300 kB here) does not fit under 50 kB; the text model (770 kB) does not
/// fit under 500 kB, after the checkpoint, the splats and the binary model were written.
#[test]
fn train_on_a_full_disk_keeps_the_previous_run_and_resumes() {
    let scratch = tempfile::tempdir().unwrap();
    let fresh = scratch.path().join("fresh");
    let out = glomesh(&train(&fresh, "4", false), Some(100));
    assert_eq!(out.status.code(), Some(1));
    assert!(
        !fresh.exists(),
        "a failed start left {:?}",
        snapshot(&fresh)
    );

    let run = scratch.path().join("run");
    ok(&train(&run, "2", false));
    fails_and_keeps(
        "train, first checkpoint",
        &train(&run, "4", false),
        100,
        &run,
    );
    let results: Vec<PathBuf> = ["splats.ply", "sparse", "sparse_txt", "config.toml"]
        .iter()
        .map(|n| run.join(n))
        .collect();
    let previous: Vec<_> = results.iter().map(|p| snapshot_or_file(p)).collect();
    let out = glomesh(&train(&run, "4", false), Some(1000));
    assert_eq!(out.status.code(), Some(1));
    let now: Vec<_> = results.iter().map(|p| snapshot_or_file(p)).collect();
    assert_eq!(now, previous, "results changed by a failed run");
    let hidden: Vec<_> = snapshot(&run)
        .into_keys()
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "left {hidden:?}");

    // Its checkpoint is the failed run's last state: resumed, it ends as an uninterrupted run.
    ok(&train(&run, "4", true));
    let reference = scratch.path().join("reference");
    ok(&train(&reference, "4", false));
    for name in ["splats.ply", "sparse", "sparse_txt", "config.toml"] {
        assert_eq!(
            snapshot_or_file(&run.join(name))
                .into_values()
                .collect::<Vec<_>>(),
            snapshot_or_file(&reference.join(name))
                .into_values()
                .collect::<Vec<_>>(),
            "{name}"
        );
    }
}

fn snapshot_or_file(path: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    if path.is_dir() {
        snapshot(path)
    } else {
        BTreeMap::from([(path.to_path_buf(), std::fs::read(path).unwrap_or_default())])
    }
}

/// sfm: the binary model (450 kB) fits under 500 kB, the text one (760 kB) does not;
/// triangulate (of the smaller incremental model): its 160 kB images.bin does not fit under
/// 100 kB.
#[test]
fn sfm_triangulate_and_render_on_a_full_disk_keep_the_previous_outputs() {
    let scratch = tempfile::tempdir().unwrap();
    let db = lund().join("database.db");
    let sfm_out = scratch.path().join("sfm");
    let sfm = |mapper: &str| {
        os(&[&"sfm", &"--database", &db, &"--output", &sfm_out, &"--text"])
            .into_iter()
            .chain(os(&[&"--mapper", &mapper]))
            .collect::<Vec<_>>()
    };
    ok(&sfm("incremental"));
    fails_and_keeps("sfm", &sfm("auto"), 1000, &sfm_out);

    let parent = scratch.path().join("tri");
    let tri = parent.join("model");
    let model = sfm_out.join("0");
    let triangulate = os(&[
        &"triangulate",
        &"--database",
        &db,
        &"--model",
        &model,
        &"--output",
        &tri,
        &"--text",
    ]);
    ok(&triangulate);
    fails_and_keeps("triangulate", &triangulate, 200, &parent);

    let garden = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/garden-mini/sparse");
    let renders = scratch.path().join("renders");
    let render_out = renders.join("out");
    let render = |extra: &str| {
        os(&[
            &"render",
            &"--cpu",
            &"--near",
            &"0.5",
            &"--model",
            &garden,
            &"--out",
            &render_out,
            &extra,
        ])
    };
    ok(&render("--antialiased"));
    // Each PNG is about 17 kB: the first one fails under 8 kB.
    fails_and_keeps("render", &render("--depth"), 16, &renders);
}
