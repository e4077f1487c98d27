//! Checkpoints through `train --resume`: a real run's `latest.ckpt` (made here, 2 steps) cut,
//! garbled in its framing or header, or holding values of another run. The run directory must
//! keep its bytes.

use std::path::{Path, PathBuf};

use super::harness::{lund, snapshot, Case, Scratch};
use crate::args;
use glomesh::train::checkpoint::Checkpoint;

fn train(model: &Path, output: &Path, steps: u32, resume: bool) -> Vec<std::ffi::OsString> {
    let mut a = args![
        "train",
        "--model",
        model,
        "--images",
        lund().join("images"),
        "--output",
        output,
        "--steps",
        steps.to_string(),
        "--downscale",
        "4",
        "--eval-every",
        "0"
    ];
    if resume {
        a.push("--resume".into());
    }
    a
}

/// A finished 2-step run of lund-mini at `dir`.
fn real_run(dir: &Path) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(train(&lund().join("sparse/0"), dir, 2, false))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A copy of the run at `from` with `latest.ckpt` replaced by `bytes`.
fn run_with(s: &Scratch, from: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let to = s.path(name);
    for (path, content) in snapshot(from) {
        let rel = path.strip_prefix(from).unwrap();
        let target = to.join(rel);
        if content.is_empty() && path.is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            continue;
        }
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::write(&target, content).unwrap();
    }
    std::fs::write(to.join("checkpoints/latest.ckpt"), bytes).unwrap();
    to
}

/// The checkpoint's bytes with its JSON header changed by `edit` (framing kept consistent).
fn with_header(bytes: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[20..20 + len]).unwrap();
    edit(&mut header);
    let header = serde_json::to_vec(&header).unwrap();
    let mut out = bytes[..12].to_vec();
    out.extend((header.len() as u64).to_le_bytes());
    out.extend(&header);
    out.extend(&bytes[20 + len..]);
    out
}

pub fn cases(s: &Scratch) -> Vec<Case> {
    let base = s.path("run");
    real_run(&base);
    let ckpt = std::fs::read(base.join("checkpoints/latest.ckpt")).unwrap();
    let parsed = Checkpoint::from_bytes(&ckpt).unwrap();
    let edited = |edit: &dyn Fn(&mut Checkpoint)| {
        let mut c = parsed.clone();
        edit(&mut c);
        c.to_bytes().unwrap()
    };
    let mut trailing = ckpt.clone();
    trailing.extend_from_slice(b"more");
    let mut version = ckpt.clone();
    version[8..12].copy_from_slice(&3u32.to_le_bytes());
    let mut header_len = ckpt.clone();
    header_len[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
    let mut header_garbled = ckpt.clone();
    header_garbled[20] = b'[';
    let table: Vec<(&str, Vec<u8>, Vec<&str>)> = vec![
        ("empty", Vec::new(), vec!["truncated in magic"]),
        (
            "bad magic",
            b"NOTACKPT".iter().chain(&ckpt[8..]).copied().collect(),
            vec!["not a glomesh checkpoint"],
        ),
        ("version 3", version, vec!["version 3"]),
        (
            "header length huge",
            header_len,
            vec!["truncated in header"],
        ),
        ("header not JSON", header_garbled, vec!["header"]),
        (
            "cut half way",
            ckpt[..ckpt.len() / 2].to_vec(),
            vec!["truncated in"],
        ),
        ("trailing bytes", trailing, vec!["4 unexpected bytes"]),
        (
            "Gaussian count beyond the file",
            with_header(&ckpt, |h| h["num_gaussians"] = 1_000_000_000_000u64.into()),
            vec!["truncated in group values"],
        ),
        (
            "RNG seed 3 bytes",
            with_header(&ckpt, |h| h["rng_seed"] = serde_json::json!([1, 2, 3])),
            vec!["RNG seed has 3 bytes"],
        ),
        (
            "options of another run",
            edited(&|c| c.options["train"]["joint_ba"]["weight"] = serde_json::json!(7.5)),
            vec!["train.joint_ba.weight = 7.5"],
        ),
        (
            "images of another model",
            edited(&|c| c.image_ids[0].0 += 100),
            vec!["images or track points differ"],
        ),
        (
            "SH degree 9",
            edited(&|c| c.sh_degree = 9),
            vec!["SH degree 9"],
        ),
        (
            "step 2^40",
            edited(&|c| c.step = 1 << 40),
            vec!["step 1099511627776"],
        ),
        (
            "NaN mean",
            edited(&|c| c.groups[0].values[4] = f32::NAN),
            vec!["NaN"],
        ),
        (
            "zero pose quaternion",
            edited(&|c| {
                c.cam_from_world[1].rotation = nalgebra::UnitQuaternion::new_unchecked(
                    nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0),
                )
            }),
            vec!["quaternion"],
        ),
    ];
    let mut cases = Vec::new();
    let model = lund().join("sparse/0");
    for (k, (name, bytes, expect)) in table.into_iter().enumerate() {
        let run = run_with(s, &base, &format!("run-{k}"), &bytes);
        let mut expect = expect;
        expect.insert(0, "latest.ckpt");
        let case = Case::new(
            format!("checkpoint {name}"),
            train(&model, &run, 4, true),
            &expect,
        )
        .keep(&run);
        cases.push(case);
    }
    let dir_run = run_with(s, &base, "run-dir", b"");
    std::fs::remove_file(dir_run.join("checkpoints/latest.ckpt")).unwrap();
    std::fs::create_dir(dir_run.join("checkpoints/latest.ckpt")).unwrap();
    cases.push(
        Case::new(
            "checkpoint is a directory",
            train(&model, &dir_run, 4, true),
            &["latest.ckpt", "is a directory, expected a file"],
        )
        .keep(&dir_run),
    );
    let out = s.out();
    cases.push(
        Case::new(
            "checkpoint missing",
            train(&model, &out, 4, true),
            &["--resume: no checkpoint at", "latest.ckpt"],
        )
        .keep(&out),
    );
    cases
}
