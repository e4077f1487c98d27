//! The trainer's options and tables: one source of defaults (`--dump-config` is what a run
//! uses), `--config` layered under the flags, a resume that refuses a changed option by name,
//! and a parameter group added by one table entry (Adam, MCMC relocation, checkpoints).

use std::path::{Path, PathBuf};
use std::process::Command;

use glomesh::gpu::GpuContext;
use glomesh::io::colmap_model::read_model;
use glomesh::train::adam::{adam_step, AdamOptions};
use glomesh::train::config::TrainConfig;
use glomesh::train::joint_ba::TrackObservations;
use glomesh::train::params::{LrRule, ParamGroup, Relocation};
use glomesh::train::run::{initial_gaussians, run_training, scaled_model, TrainRun};
use glomesh::train::trainer::terms::{GpuInputs, Readbacks, Term, TermStage};
use glomesh::train::trainer::{TrainOptions, Trainer, TrainingError};
use glomesh::train::views::{load_views, pinhole_model, ViewOptions};

const DOWNSCALE: u32 = 8;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini")
}

fn glomesh(args: &[&str]) -> std::process::Output {
    let runtime = tempfile::tempdir().unwrap();
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .env("XDG_RUNTIME_DIR", runtime.path())
        .output()
        .expect("glomesh runs")
}

fn stdout(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

#[test]
fn dump_config_is_the_config_a_run_uses() {
    let defaults = stdout(&glomesh(&["train", "--dump-config"]));
    assert_eq!(
        TrainConfig::from_toml(&defaults).unwrap(),
        TrainConfig::default()
    );
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let model = fixture().join("sparse/0");
    let images = fixture().join("images");
    let flags = [
        "--steps",
        "2",
        "--downscale",
        "8",
        "--eval-every",
        "0",
        "--seed",
        "3",
    ];
    let mut args = vec!["train", "--model", model.to_str().unwrap()];
    args.extend(["--images", images.to_str().unwrap()]);
    args.extend(["--output", run_dir.to_str().unwrap()]);
    args.extend(flags);
    stdout(&glomesh(&args));
    let used = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    let mut dump = vec!["train", "--dump-config"];
    dump.extend(flags);
    assert_eq!(used, stdout(&glomesh(&dump)));

    // A config file under the flags: its steps, the flag's cap, defaults elsewhere.
    let file = dir.path().join("c.toml");
    std::fs::write(&file, "[train]\nsteps = 5\n[train.mcmc]\ncap_max = 9\n").unwrap();
    let layered = stdout(&glomesh(&[
        "train",
        "--dump-config",
        "--config",
        file.to_str().unwrap(),
        "--max-gaussians",
        "11",
    ]));
    let layered = TrainConfig::from_toml(&layered).unwrap();
    assert_eq!(layered.train.steps, 5);
    assert_eq!(layered.train.mcmc.cap_max, 11);
    assert_eq!(layered.train.loss, TrainConfig::default().train.loss);
    std::fs::write(&file, "[train.mcmc]\ncap_maxx = 9\n").unwrap();
    let bad = glomesh(&["train", "--dump-config", "--config", file.to_str().unwrap()]);
    let message = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && message.contains("c.toml") && message.contains("cap_maxx"));
}

/// README's table of defaults is `--dump-config`'s output, not a copy that can drift.
#[test]
fn readme_defaults_are_the_dumped_config() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"));
    let readme = readme.unwrap();
    let block = readme
        .split("<!-- dump-config: begin -->\n```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```\n<!-- dump-config: end -->").next())
        .expect("README has the dump-config block");
    assert_eq!(block, TrainConfig::default().to_toml().unwrap());
}

fn base_run(output: &Path, steps: u32) -> TrainRun {
    TrainRun {
        model: fixture().join("sparse/0"),
        images: fixture().join("images"),
        output: output.to_path_buf(),
        options: TrainOptions {
            steps,
            seed: 5,
            checkpoint_every: 0,
            eval_every: 0,
            ..Default::default()
        },
        views: ViewOptions {
            downscale: DOWNSCALE,
            ..Default::default()
        },
        init: Default::default(),
        resume: false,
        ground_truth: None,
        progress: false,
    }
}

#[test]
fn resume_refuses_a_changed_option_by_name() {
    let ctx = GpuContext::new().expect("GPU");
    let dir = tempfile::tempdir().unwrap();
    let mut run = base_run(&dir.path().join("run"), 3);
    run_training(&ctx, &run).expect("first part");
    run.resume = true;
    run.options.steps = 5;
    let mut changed = run.clone();
    changed.options.joint_ba.weight = 2.0;
    let err = run_training(&ctx, &changed).unwrap_err().to_string();
    assert!(
        err.contains("latest.ckpt") && err.contains("train.joint_ba.weight"),
        "{err}"
    );
    let mut changed = run.clone();
    changed.init.opacity = 0.5;
    let err = run_training(&ctx, &changed).unwrap_err().to_string();
    assert!(err.contains("init.opacity"), "{err}");
    // The step count and the intervals may change.
    run.options.log_every = 1;
    run.options.eval_every = 2;
    let report = run_training(&ctx, &run).expect("resume with more steps");
    assert_eq!((report.resumed_from_step, report.steps), (Some(3), 5));
}

/// Writes a fixed gradient into one parameter group every step (a stand-in for the mesh
/// phase's SDF term).
struct ConstantGradient {
    group: &'static str,
    grad: wgpu::Buffer,
}

impl Term for ConstantGradient {
    fn name(&self) -> &'static str {
        "constant_gradient"
    }

    fn stage(&self) -> TermStage {
        TermStage::Parameters
    }

    fn encode<'a>(
        &'a self,
        inputs: &GpuInputs<'a>,
        encoder: &mut wgpu::CommandEncoder,
        _reads: &mut Readbacks<'a>,
    ) -> Result<(), TrainingError> {
        let g = inputs
            .params
            .groups
            .iter()
            .position(|g| g.name == self.group);
        let target = &inputs.params.grads[g.expect("the dummy group")];
        encoder.copy_buffer_to_buffer(&self.grad, 0, target, 0, self.grad.size());
        Ok(())
    }
}

fn lund_mini_trainer<'a>(ctx: &'a GpuContext, options: TrainOptions) -> Trainer<'a> {
    let model = pinhole_model(&read_model(fixture().join("sparse/0")).unwrap());
    let view_options = ViewOptions {
        downscale: DOWNSCALE,
        ..Default::default()
    };
    let views = load_views(&model, &fixture().join("images"), &view_options).unwrap();
    let tracks = TrackObservations::from_model(&scaled_model(&model, DOWNSCALE)).unwrap();
    let gaussians = initial_gaussians(&model, &Default::default()).unwrap();
    Trainer::new(ctx, options, views, tracks, &gaussians).unwrap()
}

const DUMMY: ParamGroup = ParamGroup {
    name: "dummy",
    stride: 2,
    lr: LrRule::Constant(0.01),
    relocation: Relocation::Copy,
};

/// One table entry and one term: Adam steps the group as the CPU reference does, MCMC
/// relocation and growth copy its rows with their Gaussians, a checkpoint carries it, and a
/// run without it refuses that checkpoint.
#[test]
fn a_dummy_group_is_one_table_entry() {
    let ctx = GpuContext::new().expect("GPU");
    let mut options = TrainOptions {
        seed: 2,
        ..Default::default()
    };
    options.mcmc.refine_start = 2;
    options.mcmc.refine_every = 3;
    let mut trainer = lund_mini_trainer(&ctx, options.clone());
    let n = trainer.num_gaussians();
    // Row i holds (i, −i): after a refinement, a row tells which Gaussian it was copied from.
    let values: Vec<f32> = (0..n).flat_map(|i| [i as f32, -(i as f32)]).collect();
    trainer.add_group(DUMMY, values.clone()).unwrap();
    let grads: Vec<f32> = (0..2 * n).map(|k| ((k % 7) as f32 - 3.0) * 1e-3).collect();
    let grad = ctx.storage_buffer_from_slice("dummy grad", &grads, wgpu::BufferUsages::empty());
    let term = ConstantGradient {
        group: "dummy",
        grad,
    };
    trainer.add_term(Box::new(term)).unwrap();
    assert!(trainer.term_names().contains(&"constant_gradient"));

    // Steps 1–2: Adam only (the first refinement is at step 3).
    let mut reference = values.clone();
    let (mut m, mut v) = (vec![0.0; reference.len()], vec![0.0; reference.len()]);
    let adam = AdamOptions::default();
    for t in 1..=2 {
        trainer.step().unwrap();
        adam_step(&mut reference, &grads, &mut m, &mut v, t, 0.01, &adam).unwrap();
    }
    let after = trainer.parameters().unwrap();
    let got = after.get("dummy").unwrap();
    let worst = got
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    // Relative: the values reach a few hundred, where one f32 ulp is 3e-5.
    assert!(
        worst <= 1e-6 * n as f32,
        "GPU Adam vs CPU reference: {worst}"
    );

    // Step 3 refines: every row is still some Gaussian's pair, and Gaussians sharing a row
    // (a source and its copies) share their means too.
    trainer.step().unwrap();
    let table = trainer.parameters().unwrap();
    let rows = table.get("dummy").unwrap();
    let means = table.get("means").unwrap();
    assert!(trainer.num_gaussians() > n, "MCMC grew the scene");
    assert_eq!(rows.len(), 2 * trainer.num_gaussians());
    let mut copies = 0;
    for i in 0..trainer.num_gaussians() {
        for j in 0..i {
            if rows[2 * i..2 * i + 2] == rows[2 * j..2 * j + 2] {
                assert_eq!(
                    means[3 * i..3 * i + 3],
                    means[3 * j..3 * j + 3],
                    "{i} copies {j}"
                );
                copies += 1;
            }
        }
    }
    assert!(copies >= trainer.num_gaussians() - n, "{copies} copies");

    // The checkpoint carries the group bit for bit; a run without the group refuses it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("latest.ckpt");
    trainer.save_checkpoint(&path).unwrap();
    let mut resumed = lund_mini_trainer(&ctx, options.clone());
    resumed.add_group(DUMMY, values).unwrap();
    resumed.resume_from(&path).unwrap();
    let bits = |t: &glomesh::train::params::ParamArrays| -> Vec<u32> {
        t.values.iter().flatten().map(|v| v.to_bits()).collect()
    };
    assert_eq!(bits(&resumed.parameters().unwrap()), bits(&table));
    let mut plain = lund_mini_trainer(&ctx, options);
    let err = plain.resume_from(&path).unwrap_err().to_string();
    assert!(err.contains("dummy×2"), "{err}");
}

/// A finished run is not trained over silently: again into it is refused without --resume or
/// --force, and a resume whose checkpoint is past --steps is refused (it would stop at once and
/// report the checkpoint's step), each in one line.
#[test]
fn a_finished_run_is_resumed_or_forced_never_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let (model, images) = (fixture().join("sparse/0"), fixture().join("images"));
    let args = |extra: &[&str]| -> std::process::Output {
        let mut a = vec!["train", "--model", model.to_str().unwrap()];
        a.extend(["--images", images.to_str().unwrap()]);
        a.extend(["--output", run_dir.to_str().unwrap()]);
        a.extend(["--downscale", "8", "--eval-every", "0"]);
        a.extend_from_slice(extra);
        glomesh(&a)
    };
    stdout(&args(&["--steps", "3"]));
    let one_line = |out: &std::process::Output, needles: &[&str]| {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        for n in needles {
            assert!(err.contains(n), "{n:?} not in {err}");
        }
    };
    let splats = std::fs::read(run_dir.join("splats.ply")).unwrap();
    one_line(
        &args(&["--steps", "3"]),
        &["holds a run", "--resume", "--force"],
    );
    one_line(
        &args(&["--steps", "2", "--resume"]),
        &["--steps 2", "at step 3", "at least 3"],
    );
    assert_eq!(std::fs::read(run_dir.join("splats.ply")).unwrap(), splats);
    // At the checkpoint's step, a resume has nothing left to do and ends sanely.
    stdout(&args(&["--steps", "3", "--resume"]));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.json")).unwrap();
    assert!(metrics.contains("\"steps\": 3"), "{metrics}");
    stdout(&args(&["--steps", "2", "--force"]));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.json")).unwrap();
    assert!(metrics.contains("\"steps\": 2"), "{metrics}");
}
