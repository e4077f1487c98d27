//! The bad-input corpus: every subcommand given hostile files and options, all made here from
//! `fixtures/` (no committed blobs). Each case must end with the expected exit status (never a
//! panic, 101, nor an abort, 134, nor any signal), exactly one stderr line `error: ...` naming
//! the file (or option) and the problem, no Debug dump, and every output that existed before
//! byte-identical after. The cases are tables in `tests/corpus/`; a case is a few lines.
//!
//! `GLOMESH_CORPUS_PRINT=1` prints each case's error line; `GLOMESH_CORPUS_SKIPPED=1` also runs
//! the cases marked as known failures of another module.

#[path = "corpus/checkpoints.rs"]
mod checkpoints;
#[path = "corpus/databases.rs"]
mod databases;
#[path = "corpus/harness.rs"]
mod harness;
#[path = "corpus/images.rs"]
mod images;
#[path = "corpus/meshes.rs"]
mod meshes;
#[path = "corpus/models.rs"]
mod models;
#[path = "corpus/options.rs"]
mod options;
#[path = "corpus/outputs.rs"]
mod outputs;
#[path = "corpus/splats.rs"]
mod splats;
#[path = "corpus/stages.rs"]
mod stages;

use std::ffi::OsString;
use std::path::Path;

use harness::{count_by_subcommand, lund, run_cases, Case, Scratch};

/// `train` on lund-mini, small and short (every corpus case fails before training).
fn train_args(model: &Path, output: &Path) -> Vec<OsString> {
    train_images_args(model, &lund().join("images"), output)
}

fn train_images_args(model: &Path, images: &Path, output: &Path) -> Vec<OsString> {
    args![
        "train",
        "--model",
        model,
        "--images",
        images,
        "--output",
        output,
        "--steps",
        "2",
        "--downscale",
        "4"
    ]
}

/// Every subcommand `glomesh --help` lists (read from it, so a new one needs its cases).
fn subcommands() -> Vec<String> {
    let help = std::process::Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout).into_owned();
    let listed = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "));
    let names: Vec<String> = listed
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|name| name != "help")
        .collect();
    assert!(names.len() >= 12, "subcommands read from --help: {names:?}");
    names
}

#[test]
fn bad_input_corpus() {
    let s = Scratch::default();
    let groups: Vec<(&str, Vec<Case>)> = vec![
        ("binary models", models::binary_cases(&s)),
        ("text models", models::text_cases(&s)),
        ("model directories", models::directory_cases(&s)),
        ("databases", databases::cases(&s)),
        ("splat PLYs", splats::cases(&s)),
        ("meshes", meshes::cases(&s)),
        ("images", images::cases(&s)),
        ("checkpoints", checkpoints::cases(&s)),
        ("options", options::cases(&s)),
        ("outputs over inputs", outputs::cases(&s)),
        ("mesh, reconstruct, report", stages::cases(&s)),
    ];
    for (group, cases) in &groups {
        println!("{group}: {} cases", cases.len());
    }
    let cases: Vec<Case> = groups.into_iter().flat_map(|(_, c)| c).collect();
    let counts = count_by_subcommand(&cases);
    println!("{} cases by subcommand: {counts:?}", cases.len());
    assert!(cases.len() >= 150, "only {} cases", cases.len());
    for command in subcommands() {
        assert!(counts.contains_key(&command), "no case for {command}");
    }
    run_cases(&cases);
}
