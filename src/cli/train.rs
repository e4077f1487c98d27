//! `glomesh train`: its flags (defaults from [`TrainConfig::default`], the one source), their
//! layering over a `--config` file, and the run.

use std::path::PathBuf;

use clap::parser::ValueSource;
use clap::ArgMatches;
use glomesh::train::config::TrainConfig;

use crate::options::{at_least_one, check_output, in_range, non_negative};

fn defaults() -> TrainConfig {
    TrainConfig::default()
}

/// Joint pose–appearance training (GloSplat): splats, refined poses and track points.
/// Writes OUTPUT/splats.ply, OUTPUT/sparse (+ sparse_txt), OUTPUT/metrics.json,
/// OUTPUT/config.toml and OUTPUT/checkpoints/latest.ckpt. A flag given on the command line
/// overrides the `--config` file, which overrides the defaults (`--dump-config` prints them).
#[derive(clap::Args)]
pub struct TrainArgs {
    /// Sparse model directory (e.g. from `glomesh sfm`).
    #[arg(
        long,
        value_name = "SPARSE_DIR",
        required_unless_present = "dump_config"
    )]
    pub model: Option<PathBuf>,
    /// The model's images.
    #[arg(long, value_name = "DIR", required_unless_present = "dump_config")]
    pub images: Option<PathBuf>,
    /// Run directory.
    #[arg(long, value_name = "RUN_DIR", required_unless_present = "dump_config")]
    pub output: Option<PathBuf>,
    /// Options from a TOML file (the layout `--dump-config` prints; missing keys keep their
    /// defaults).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Print the options this run would use (defaults, `--config`, flags) as TOML and exit.
    #[arg(long)]
    pub dump_config: bool,
    /// Optimizer steps.
    #[arg(long, default_value_t = defaults().train.steps)]
    pub steps: u32,
    /// Integer downscale of images and intrinsics.
    #[arg(long, default_value_t = defaults().views.downscale)]
    pub downscale: u32,
    /// Seeds the view order, MCMC sampling and the mean noise.
    #[arg(long, default_value_t = defaults().train.seed)]
    pub seed: u64,
    /// Cap on the Gaussian count (MCMC growth stops there).
    #[arg(long, default_value_t = defaults().train.mcmc.cap_max)]
    pub max_gaussians: usize,
    /// Composite transparent images onto white and render on white (NeRF-synthetic).
    #[arg(long)]
    pub white_background: bool,
    /// Ablation: no Huber reprojection term (poses follow the photometric loss only).
    #[arg(long)]
    pub no_joint_ba: bool,
    /// Ablation: poses stay at the model's.
    #[arg(long)]
    pub freeze_poses: bool,
    /// Ablation: the track points are the Gaussian centres they started as (no separate X_k).
    #[arg(long)]
    pub merge_tracks: bool,
    /// The mesh in the loop (MILo + Meshfacto): from `train.mesh.start_fraction` of the steps
    /// on, a mesh of the pivots' learnable SDF is pulled to the splats' depth and normals and
    /// smoothed; the run writes pivot_sdf.bin, which `glomesh mesh` extracts.
    #[arg(long)]
    pub mesh: bool,
    /// Checkpoint every this many steps (0: only at the end).
    #[arg(long, default_value_t = defaults().train.checkpoint_every)]
    pub checkpoint_every: u32,
    /// Continue from OUTPUT/checkpoints/latest.ckpt (refused if an option other than the
    /// step count or an interval changed, or if --steps is below the checkpoint's step).
    #[arg(long)]
    pub resume: bool,
    /// Train anew into an OUTPUT that holds a run (refused without --resume or --force).
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// Ground-truth poses (COLMAP model or NeRF transforms JSON) for pose metrics.
    #[arg(long, value_name = "MODEL|JSON")]
    pub gt: Option<PathBuf>,
    /// Evaluate the held-out views every N steps (0: only at the end); the PSNR shows in the
    /// progress bar, the curve goes to metrics.json.
    #[arg(long, value_name = "N", default_value_t = defaults().train.eval_every)]
    pub eval_every: u32,
    /// Pose learning rate of the rotation, radians per step (gsplat's).
    #[arg(long, value_name = "RAD", default_value_t = defaults().train.pose.lr_rotation)]
    pub pose_lr_rotation: f64,
    /// Pose learning rate of the translation, scene units per step (gsplat's).
    #[arg(long, value_name = "UNITS", default_value_t = defaults().train.pose.lr_translation)]
    pub pose_lr_translation: f64,
    /// Fraction the pose rates decay to over the decay steps (1: constant).
    #[arg(long, value_name = "F", default_value_t = defaults().train.pose.lr_final_fraction)]
    pub pose_lr_final_fraction: f64,
    /// Steps over which the pose rates decay.
    #[arg(long, value_name = "N", default_value_t = defaults().train.pose.lr_decay_steps)]
    pub pose_lr_decay_steps: u32,
    /// Poses stay fixed up to this step, then follow their gradients.
    #[arg(long, value_name = "N", default_value_t = defaults().train.pose.start_step)]
    pub pose_start_step: u32,
    /// Rounds of Ceres bundle adjustment (poses and track points) before a joint run (0: none).
    #[arg(long, value_name = "N", default_value_t = defaults().train.pre_bundle.rounds)]
    pub pre_ba_rounds: u32,
    /// λ_BA, the weight of the reprojection term.
    #[arg(long, value_name = "W", default_value_t = defaults().train.joint_ba.weight)]
    pub ba_weight: f64,
    /// Print steps/s and the time split per phase and term (waits for the GPU after each:
    /// more syncs per step).
    #[arg(long)]
    pub bench: bool,
    /// Print metrics.json instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Sets `$dst = $value` for each flag `$id` given on the command line.
macro_rules! given_flags {
    ($given:ident; $($id:literal => $dst:expr, $value:expr;)*) => {
        $(if $given($id) {
            $dst = $value;
        })*
    };
}

impl TrainArgs {
    /// The options of this run: defaults, then `--config`, then the flags given on the command
    /// line (`matches` tells which were).
    pub fn config(&self, matches: &ArgMatches) -> anyhow::Result<TrainConfig> {
        let mut c = match &self.config {
            Some(path) => glomesh::io::toml_file::read::<TrainConfig>(path)?,
            None => TrainConfig::default(),
        };
        let given = |id: &str| matches.value_source(id) == Some(ValueSource::CommandLine);
        given_flags! { given;
            "steps" => c.train.steps, self.steps;
            "downscale" => c.views.downscale, self.downscale;
            "seed" => c.train.seed, self.seed;
            "max_gaussians" => c.train.mcmc.cap_max, self.max_gaussians;
            "no_joint_ba" => c.train.joint_ba_enabled, false;
            "freeze_poses" => c.train.pose.freeze_all, true;
            "merge_tracks" => c.train.merge_tracks, true;
            "mesh" => c.train.mesh.enabled, true;
            "checkpoint_every" => c.train.checkpoint_every, self.checkpoint_every;
            "eval_every" => c.train.eval_every, self.eval_every;
            "pose_lr_rotation" => c.train.pose.lr_rotation, self.pose_lr_rotation;
            "pose_lr_translation" => c.train.pose.lr_translation, self.pose_lr_translation;
            "pose_lr_final_fraction" => c.train.pose.lr_final_fraction, self.pose_lr_final_fraction;
            "pose_lr_decay_steps" => c.train.pose.lr_decay_steps, self.pose_lr_decay_steps;
            "pose_start_step" => c.train.pose.start_step, self.pose_start_step;
            "pre_ba_rounds" => c.train.pre_bundle.rounds, self.pre_ba_rounds;
            "ba_weight" => c.train.joint_ba.weight, self.ba_weight;
            "bench" => c.train.phase_syncs, true;
            "white_background" => c.views.background, [1.0; 3];
            "white_background" => c.train.render.background, [1.0; 3];
        }
        // A cap of 0 leaves MCMC nothing to keep; a downscale of 0 divides by zero.
        let cap = c.train.mcmc.cap_max as u64;
        at_least_one(
            "max-gaussians",
            cap,
            "must be at least 1 (the cap on the Gaussian count)",
        )?;
        at_least_one("downscale", c.views.downscale.into(), "must be at least 1")?;
        at_least_one("steps", c.train.steps.into(), "must be at least 1")?;
        let pose = &c.train.pose;
        let fraction = pose.lr_final_fraction;
        in_range(
            "pose-lr-final-fraction",
            fraction,
            (0.0, 1.0),
            "must lie in [0, 1]",
        )?;
        non_negative("pose-lr-rotation", Some(pose.lr_rotation))?;
        non_negative("pose-lr-translation", Some(pose.lr_translation))?;
        non_negative("pose-lr-final-fraction", Some(pose.lr_final_fraction))?;
        non_negative("ba-weight", Some(c.train.joint_ba.weight))?;
        c.train.mesh.check().map_err(anyhow::Error::msg)?;
        Ok(c)
    }
}

/// Refuses to train over a run in `output` unless asked to (--resume or --force), and a resume
/// whose checkpoint is past --steps (it would stop at once and report the checkpoint's step).
fn check_existing_run(
    output: &std::path::Path,
    checkpoint: &std::path::Path,
    (resume, force): (bool, bool),
    steps: u32,
) -> anyhow::Result<()> {
    if resume {
        let at = glomesh::train::checkpoint::load(checkpoint)?.step;
        if at > u64::from(steps) {
            anyhow::bail!(
                "--steps {steps}: {} is at step {at}; ask for at least {at} steps to resume, \
                 or --force to train anew",
                checkpoint.display()
            );
        }
        return Ok(());
    }
    let existing = ["splats.ply", "metrics.json", "checkpoints/latest.ckpt"]
        .map(|name| output.join(name))
        .into_iter()
        .find(|path| path.exists());
    match existing {
        Some(path) if !force => anyhow::bail!(
            "--output {}: holds a run ({}); --resume to continue it, --force to train anew",
            output.display(),
            path.display()
        ),
        _ => Ok(()),
    }
}

/// `glomesh train` (see [`TrainArgs`]).
pub fn run(args: TrainArgs, matches: &ArgMatches) -> anyhow::Result<()> {
    let config = args.config(matches)?;
    if args.dump_config {
        print!("{}", config.to_toml()?);
        return Ok(());
    }
    let (Some(model), Some(images), Some(output)) = (args.model, args.images, args.output) else {
        anyhow::bail!("--model, --images and --output are required (clap checks them)");
    };
    let mut inputs = vec![("--model", model.as_path()), ("--images", &images)];
    inputs.extend(args.gt.as_deref().map(|g| ("--gt", g)));
    let written = [
        "sparse",
        "sparse_txt",
        "splats.ply",
        "metrics.json",
        "config.toml",
        "checkpoints",
    ]
    .map(|n| output.join(n));
    check_output("--output", &output, &inputs, &written)?;
    // Before any work and before anything is created in the run directory.
    let checkpoint = output.join("checkpoints/latest.ckpt");
    if args.resume {
        // "No checkpoint" would be wrong for a directory or a device in its place.
        glomesh::io::check_input_file(&checkpoint)
            .map_err(|e| anyhow::anyhow!("--resume: {}: {e}", checkpoint.display()))?;
        if !checkpoint.is_file() {
            return Err(glomesh::train::run::TrainRunError::NoCheckpoint(checkpoint).into());
        }
    }
    check_existing_run(
        &output,
        &checkpoint,
        (args.resume, args.force),
        config.train.steps,
    )?;
    let run = glomesh::train::run::TrainRun {
        model,
        images,
        output,
        options: config.train,
        views: config.views,
        init: config.init,
        resume: args.resume,
        ground_truth: args.gt,
        progress: true,
    };
    // Inputs first (model, images, the Ceres bundle adjustment), the GPU after: bad input is
    // reported before any GPU work.
    let prepared =
        glomesh::train::run::prepare_training(&run).map_err(|e| match (e, &run.ground_truth) {
            // The pose comparison's message does not know the file.
            (glomesh::train::run::TrainRunError::PoseMetrics(m), Some(gt)) => {
                anyhow::anyhow!("--gt {}: {m}", gt.display())
            }
            (e, _) => e.into(),
        })?;
    // Held until the run directory is complete: a second run into it is refused.
    let _lock = glomesh::io::lock::OutputLock::acquire(&run.output)?;
    let ctx = glomesh::gpu::GpuContext::new()?;
    let checkpoints = run.output.join("checkpoints");
    let had_checkpoints = checkpoints.exists();
    let report = glomesh::train::run::train_prepared(&ctx, &run, prepared);
    if report.is_err() && !had_checkpoints {
        // A failed start (a full disk before the first checkpoint) leaves no empty
        // checkpoints/; remove_dir fails, keeping it, unless it is empty. The lock then
        // removes the run directory it created if nothing else is in it.
        let _ = std::fs::remove_dir(&checkpoints);
    }
    let report = report?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}
