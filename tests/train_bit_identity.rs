//! The trainer's structure may change, its arithmetic may not: 60 steps on lund-mini (MCMC
//! refining every 10 steps from step 10, the SH degree rising every 20) must give, at every
//! step, bit for bit the rendered image, the five Gaussian gradient buffers, the poses and the
//! track points that the trainer of commit 5c97551 gave (before the parameter-group table and
//! the loss terms). `fixtures/train-golden/lund-mini-60.json` holds those fingerprints; it was
//! written by this test with `GLOMESH_WRITE_GOLDEN=1` on that commit (trainer.rs plus the
//! `Trainer::fingerprint` hook only).
//!
//! Float atomics in the backward sum in thread order, so the comparison needs one order:
//! `LP_NUM_THREADS=1` runs lavapipe's compute on one thread. On another adapter (a real GPU)
//! the test says so and checks nothing. A kernel that changes its arithmetic on purpose
//! regenerates the file (and says so in its commit).

use std::path::{Path, PathBuf};

use glomesh::gpu::GpuContext;
use glomesh::io::colmap_model::read_model;
use glomesh::train::joint_ba::TrackObservations;
use glomesh::train::run::{initial_gaussians, scaled_model};
use glomesh::train::trainer::{TrainOptions, Trainer};
use glomesh::train::views::{load_views, pinhole_model, ViewOptions};

const DOWNSCALE: u32 = 8;
const STEPS: u32 = 60;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn golden_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/train-golden/lund-mini-60.json")
}

fn options() -> TrainOptions {
    let mut options = TrainOptions {
        steps: STEPS,
        seed: 11,
        sh_degree_interval: 20,
        ..Default::default()
    };
    options.mcmc.refine_start = 9;
    options.mcmc.refine_every = 10;
    options
}

#[test]
fn sixty_steps_are_bit_identical_to_the_recorded_trainer() {
    // Before the first GPU call: lavapipe reads it when its device starts.
    std::env::set_var("LP_NUM_THREADS", "1");
    let ctx = GpuContext::new().expect("GPU");
    let adapter = ctx.adapter_info().name.clone();
    if !adapter.contains("llvmpipe") {
        eprintln!("skipped: adapter {adapter:?} is not lavapipe (float atomics in thread order)");
        return;
    }
    let model = pinhole_model(&read_model(fixture().join("sparse/0")).unwrap());
    let views = load_views(
        &model,
        &fixture().join("images"),
        &ViewOptions {
            downscale: DOWNSCALE,
            ..Default::default()
        },
    )
    .unwrap();
    let tracks = TrackObservations::from_model(&scaled_model(&model, DOWNSCALE)).unwrap();
    let gaussians = initial_gaussians(&model, &Default::default()).unwrap();
    let mut trainer = Trainer::new(&ctx, options(), views, tracks, &gaussians).unwrap();
    let mut fingerprints: Vec<Vec<String>> = Vec::new();
    for _ in 0..STEPS {
        trainer.step().unwrap();
        let hashes = trainer.fingerprint().unwrap();
        fingerprints.push(hashes.iter().map(|h| format!("{h:016x}")).collect());
    }
    assert!(
        trainer.num_gaussians() > gaussians.len(),
        "MCMC grew the scene"
    );
    if std::env::var_os("GLOMESH_WRITE_GOLDEN").is_some() {
        std::fs::create_dir_all(golden_path().parent().unwrap()).unwrap();
        let text = serde_json::to_string_pretty(&fingerprints).unwrap();
        std::fs::write(golden_path(), text + "\n").unwrap();
        eprintln!("wrote {}", golden_path().display());
        return;
    }
    let golden: Vec<Vec<String>> =
        serde_json::from_str(&std::fs::read_to_string(golden_path()).unwrap()).unwrap();
    let names = [
        "image",
        "means",
        "log_scales",
        "quats",
        "opacity",
        "sh",
        "poses",
        "points",
    ];
    for (step, (got, want)) in fingerprints.iter().zip(&golden).enumerate() {
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            assert_eq!(g, w, "step {}: {} differs", step + 1, names[k]);
        }
    }
    assert_eq!(fingerprints.len(), golden.len());
}
