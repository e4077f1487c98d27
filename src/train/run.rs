//! `glomesh train`: a training run from a COLMAP model and its images to a run directory (a joint
//! run first bundle-adjusts the model's poses and track points, [`super::pre_bundle`]) —
//! `splats.ply`, the refined model in `sparse/` (binary and text), `metrics.json`, and
//! `checkpoints/latest.ckpt` (resumable with `--resume`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::config::TrainConfig;
use super::joint_ba::TrackObservations;
use super::mesh_loop::{sdf_group, MeshLoop};
use super::pre_bundle::{bundle_adjust_model, PreBundleReport};
pub use super::report::{peak_rss_mib, HeldOutPoint, TrainReport};
use super::trainer::{TrainOptions, Trainer, TrainingError};
use super::views::{load_views, pinhole_model, ViewOptions};
use crate::eval::pose::{compare_poses, PoseComparison, PoseMetricsOptions};
use crate::gpu::GpuContext;
use crate::io::colmap_model::{read_model, ModelFormat, SparseModel};
/// Kept here for callers of the training API; it lives with the other initializers.
pub use crate::splat::init::initial_gaussians;
use crate::splat::init::InitOptions;

/// Everything `glomesh train` takes.
#[derive(Clone, Debug)]
pub struct TrainRun {
    pub model: PathBuf,
    pub images: PathBuf,
    pub output: PathBuf,
    pub options: TrainOptions,
    pub views: ViewOptions,
    pub init: InitOptions,
    /// Continue from `output/checkpoints/latest.ckpt`.
    pub resume: bool,
    /// Ground-truth poses (COLMAP model or NeRF transforms JSON), matched by image name.
    pub ground_truth: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// Failures of `glomesh train` around the training loop itself.
#[derive(Debug, thiserror::Error)]
pub enum TrainRunError {
    #[error(transparent)]
    Model(#[from] crate::io::colmap_model::ModelError),
    #[error(transparent)]
    Views(#[from] super::views::ViewError),
    #[error(transparent)]
    Init(#[from] crate::splat::init::InitError),
    #[error(transparent)]
    Training(#[from] TrainingError),
    #[error(transparent)]
    JointBa(#[from] super::joint_ba::JointBaError),
    #[error(transparent)]
    GroundTruth(#[from] crate::io::ground_truth::GroundTruthError),
    #[error(transparent)]
    PreBundle(#[from] super::pre_bundle::PreBundleError),
    #[error("pose comparison: {0}")]
    PoseMetrics(String),
    #[error(transparent)]
    Ply(#[from] crate::splat::ply::PlyError),
    #[error(transparent)]
    Output(#[from] crate::sfm::output::OutputError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("--resume: no checkpoint at {}", .0.display())]
    NoCheckpoint(PathBuf),
    #[error(
        "{}: none of the model's {points} 3D points has a track (observations in 2 or more \
         images), and the bundle adjustment before training keeps only tracked points; use a \
         model with tracks (e.g. from `glomesh triangulate`) or --pre-ba-rounds 0",
        model.display()
    )]
    NoTracks { model: PathBuf, points: usize },
    #[error(
        "{}: the bundle adjustment before training dropped all {tracked} tracked 3D points \
         (every observation beyond {max_error_px} px); try --pre-ba-rounds 0",
        model.display()
    )]
    AllPointsDropped {
        model: PathBuf,
        tracked: usize,
        max_error_px: f64,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainRunError + '_ {
    move |source| TrainRunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The CPU half of a run: the model read and checked, the bundle adjustment before training
/// done, the images loaded, the initial Gaussians built. `glomesh train` builds it before it
/// creates a GPU context, so bad input is reported before any GPU work (and on machines where
/// the GPU would fail first, the input's error is the one shown).
pub struct PreparedRun {
    model: SparseModel,
    ground_truth: Option<Vec<(String, nalgebra::Isometry3<f64>)>>,
    pre_bundle: Option<PreBundleReport>,
    poses_vs_ground_truth_at_start: Option<PoseComparison>,
    views: Vec<super::views::TrainingView>,
    tracks: TrackObservations,
    gaussians: crate::splat::Gaussians,
}

/// A directory argument that exists must be a directory (`what` says which argument).
fn check_dir(path: &Path, must_exist: bool, what: &str) -> Result<(), TrainRunError> {
    use std::io::{Error, ErrorKind};
    let problem = if path.is_dir() {
        return Ok(());
    } else if path.exists() {
        Error::new(
            ErrorKind::NotADirectory,
            format!("is a file, expected {what}"),
        )
    } else if must_exist {
        Error::new(ErrorKind::NotFound, "no such directory")
    } else {
        return Ok(());
    };
    Err(io_err(path)(problem))
}

/// Runs `run` to the end (module docs).
pub fn run_training(ctx: &GpuContext, run: &TrainRun) -> Result<TrainReport, TrainRunError> {
    let prepared = prepare_training(run)?;
    train_prepared(ctx, run, prepared)
}

/// The CPU half of [`run_training`] (see [`PreparedRun`]).
pub fn prepare_training(run: &TrainRun) -> Result<PreparedRun, TrainRunError> {
    check_dir(&run.images, true, "the images directory")?;
    check_dir(&run.output, false, "a run directory")?;
    let mut model = pinhole_model(&read_model(&run.model)?);
    if model.images.is_empty() {
        return Err(TrainingError::NoViews(0).into());
    }
    let ground_truth = match &run.ground_truth {
        Some(path) => Some(crate::io::ground_truth::read_ground_truth(path)?),
        None => None,
    };
    // Deterministic, so a resumed run rebuilds the same tracks before its checkpoint's poses
    // and points replace the values.
    let options = &run.options;
    let points_before = model.points.len();
    let tracked = model.points.values().filter(|p| p.track.len() >= 2).count();
    // A model with poses and no points has nothing to bundle-adjust (training starts from
    // random Gaussians in the cameras' shared view).
    let pre_bundle = if options.joint_ba_enabled && !options.pose.freeze_all && points_before > 0 {
        Some(bundle_adjust_model(&mut model, &options.pre_bundle)?)
    } else {
        None
    };
    // The bundle adjustment keeps only points with tracks; had it removed them all, the next
    // error would say "no 3D points" of a model that has them. Say what is really missing.
    if model.points.is_empty() && points_before > 0 {
        return Err(if tracked == 0 {
            TrainRunError::NoTracks {
                model: run.model.clone(),
                points: points_before,
            }
        } else {
            TrainRunError::AllPointsDropped {
                model: run.model.clone(),
                tracked,
                max_error_px: options.pre_bundle.max_reprojection_error_px,
            }
        });
    }
    let poses_vs_ground_truth_at_start = match &ground_truth {
        Some(gt) => Some(pose_metrics(gt, &model.named_poses())?),
        None => None,
    };
    let views = load_views(&model, &run.images, &run.views)?;
    let tracks = TrackObservations::from_model(&scaled_model(&model, run.views.downscale))?;
    let gaussians =
        crate::splat::init::initial_gaussians_or_random(&model, &run.init, options.seed)?;
    Ok(PreparedRun {
        model,
        ground_truth,
        pre_bundle,
        poses_vs_ground_truth_at_start,
        views,
        tracks,
        gaussians,
    })
}

/// The GPU half of [`run_training`]: trains from `prepared` and writes the run directory.
pub fn train_prepared(
    ctx: &GpuContext,
    run: &TrainRun,
    prepared: PreparedRun,
) -> Result<TrainReport, TrainRunError> {
    let rss_before_training = peak_rss_mib();
    let mut trainer = Trainer::new(
        ctx,
        run.options.clone(),
        prepared.views,
        prepared.tracks,
        &prepared.gaussians,
    )?;
    trainer.record_options("views", to_json(&run.views));
    trainer.record_options("init", to_json(&run.init));
    if run.options.mesh.enabled {
        add_mesh_phase(ctx, &mut trainer)?;
    }
    let checkpoint_dir = run.output.join("checkpoints");
    std::fs::create_dir_all(&checkpoint_dir).map_err(io_err(&checkpoint_dir))?;
    let checkpoint_path = checkpoint_dir.join("latest.ckpt");
    let mut resumed_from_step = None;
    if run.resume {
        if !checkpoint_path.is_file() {
            return Err(TrainRunError::NoCheckpoint(checkpoint_path));
        }
        trainer.resume_from(&checkpoint_path)?;
        resumed_from_step = Some(trainer.state.step);
    }
    let first_step = trainer.state.step;
    let looped = train_loop(&mut trainer, run, &checkpoint_path)?;
    trainer.save_checkpoint(&checkpoint_path)?;
    let held_out = trainer.evaluate_held_out()?;
    let mut curve = looped.curve;
    curve.push(HeldOutPoint {
        step: trainer.state.step,
        wall_seconds: looped.wall_seconds,
        mean_psnr: held_out.mean_psnr,
        mean_ssim: held_out.mean_ssim,
    });
    let (refined, mut staged) = write_outputs(&trainer, run, &prepared.model)?;
    let poses_vs_ground_truth = match &prepared.ground_truth {
        Some(gt) => Some(pose_metrics(gt, &refined.named_poses())?),
        None => None,
    };
    let done = trainer.state.step - first_step;
    let peak = peak_rss_mib();
    let n = trainer.num_gaussians();
    let report = TrainReport {
        steps: trainer.state.step,
        resumed_from_step,
        wall_seconds: looped.wall_seconds,
        steps_per_second: f64::from(done) / looped.wall_seconds.max(1e-9),
        phases: trainer.times.clone(),
        num_gaussians: n,
        num_train_views: trainer.split.train.len(),
        held_out,
        held_out_curve: curve,
        evaluation_seconds: looped.evaluation_seconds,
        final_loss: trainer.last_loss,
        poses_vs_ground_truth,
        poses_vs_ground_truth_at_start: prepared.poses_vs_ground_truth_at_start,
        pre_bundle: prepared.pre_bundle,
        peak_rss_mib: peak,
        peak_rss_before_training_mib: rss_before_training,
        peak_rss_mib_per_million_gaussians: (peak - rss_before_training).max(0.0)
            / (n.max(1) as f64 / 1e6),
        adapter: ctx.adapter_info().name.clone(),
        terms: trainer.term_reports(),
    };
    let json = serde_json::to_vec_pretty(&report).unwrap_or_default();
    staged.file(&run.output.join("metrics.json"), &json)?;
    staged.commit()?;
    // A run without the mesh phase must not leave an earlier run's SDF for `glomesh mesh`.
    let stale = run.output.join(crate::surface::pivot_sdf::FILE_NAME);
    if !run.options.mesh.enabled && stale.exists() {
        std::fs::remove_file(&stale).map_err(io_err(&stale))?;
    }
    Ok(report)
}

/// The SDF group and the mesh term ([`super::mesh_loop`]), before any step or resume.
fn add_mesh_phase(ctx: &GpuContext, trainer: &mut Trainer<'_>) -> Result<(), TrainRunError> {
    let options = &trainer.options;
    let poses: Vec<_> = trainer.views().iter().map(|v| v.cam_from_world).collect();
    let cameras = trainer
        .views()
        .iter()
        .map(|v| (v.name.clone(), v.camera))
        .collect();
    let term = MeshLoop::new(
        ctx,
        &options.mesh,
        &options.mcmc,
        options.steps,
        super::trainer::scene_extent(&poses),
        cameras,
        trainer.split.train.clone(),
    )?;
    let group = sdf_group(&options.mesh);
    let n = trainer.num_gaussians();
    trainer.add_group(group, vec![0.0; n * group.stride])?;
    trainer.add_term(Box::new(term))?;
    Ok(())
}

fn to_json(value: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or(serde_json::Value::Null)
}

/// What the loop measured besides the trainer's own state.
struct LoopResult {
    curve: Vec<HeldOutPoint>,
    /// Training wall time, evaluations excluded.
    wall_seconds: f64,
    evaluation_seconds: f64,
}

/// Steps `trainer` to `run.options.steps` with a progress bar, held-out evaluations every
/// `eval_every` steps and checkpoints every `checkpoint_every`.
fn train_loop(
    trainer: &mut Trainer<'_>,
    run: &TrainRun,
    checkpoint_path: &Path,
) -> Result<LoopResult, TrainRunError> {
    let steps = run.options.steps;
    let bar = progress_bar(run.progress, steps, trainer.state.step);
    let start = Instant::now();
    let mut out = LoopResult {
        curve: Vec::new(),
        wall_seconds: 0.0,
        evaluation_seconds: 0.0,
    };
    let mut psnr_text = String::new();
    while trainer.state.step < steps {
        if let Err(error) = trainer.step() {
            bar.abandon();
            return Err(error.into());
        }
        let t = trainer.state.step;
        if let Some(loss) = trainer.last_loss {
            // L1-dominated loss ≈ mean |error|; PSNR of the training view needs the MSE, so the
            // bar shows the loss and the Gaussian count.
            let n = trainer.num_gaussians();
            bar.set_message(format!("loss {loss:.4}{psnr_text} gaussians {n}"));
        }
        let every = run.options.eval_every;
        if every > 0 && t % every == 0 && t < steps {
            let eval_start = Instant::now();
            let metrics = trainer.evaluate_held_out()?;
            out.evaluation_seconds += eval_start.elapsed().as_secs_f64();
            psnr_text = format!(" held-out PSNR {:.2} dB @{t}", metrics.mean_psnr);
            out.curve.push(HeldOutPoint {
                step: t,
                wall_seconds: start.elapsed().as_secs_f64() - out.evaluation_seconds,
                mean_psnr: metrics.mean_psnr,
                mean_ssim: metrics.mean_ssim,
            });
        }
        bar.set_position(u64::from(t));
        let every = run.options.checkpoint_every;
        if every > 0 && t % every == 0 && t < steps {
            trainer.save_checkpoint(checkpoint_path)?;
        }
    }
    bar.finish_and_clear();
    out.wall_seconds = start.elapsed().as_secs_f64() - out.evaluation_seconds;
    Ok(out)
}

fn progress_bar(shown: bool, steps: u32, position: u32) -> indicatif::ProgressBar {
    let bar = if shown {
        indicatif::ProgressBar::new(u64::from(steps))
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "train {bar:30} {pos}/{len} {per_sec} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_position(u64::from(position));
    bar
}

/// Writes splats.ply, the refined model (binary and text) and config.toml, all or none
/// (staged beside and moved into place together, [`crate::sfm::output::StagedOutputs`]), so a
/// failed or killed run leaves the previous run's results as they were; metrics.json follows
/// ([`write_metrics`]). Returns the refined model.
fn write_outputs(
    trainer: &Trainer<'_>,
    run: &TrainRun,
    model: &SparseModel,
) -> Result<(SparseModel, crate::sfm::output::StagedOutputs), TrainRunError> {
    // Complete or clean what a killed run left half-committed or half-staged.
    let names = [
        "splats.ply",
        "sparse",
        "sparse_txt",
        "config.toml",
        "metrics.json",
        crate::surface::pivot_sdf::FILE_NAME,
    ];
    crate::sfm::output_commit::recover(&run.output, &names).map_err(io_err(&run.output))?;
    let mut staged = crate::sfm::output::StagedOutputs::default();
    let gaussians = trainer.gaussians()?;
    let splats_path = run.output.join("splats.ply");
    let splats = crate::splat::ply::ply_file_bytes(&splats_path, &gaussians)?;
    staged.file(&splats_path, &splats)?;
    if let Some(logits) = trainer.group_values(super::mesh_loop::SDF_LOGITS)? {
        let path = run.output.join(crate::surface::pivot_sdf::FILE_NAME);
        staged.file(&path, &crate::surface::pivot_sdf::to_bytes(&logits))?;
    }
    let refined = refined_model(model, trainer);
    staged.model(&run.output.join("sparse"), &refined, ModelFormat::Binary)?;
    staged.model(&run.output.join("sparse_txt"), &refined, ModelFormat::Text)?;
    let config = TrainConfig {
        train: run.options.clone(),
        views: run.views.clone(),
        init: run.init.clone(),
    };
    let path = run.output.join("config.toml");
    let text = config
        .to_toml()
        .map_err(|e| io_err(&path)(std::io::Error::other(e.to_string())))?;
    staged.file(&path, text.as_bytes())?;
    Ok((refined, staged))
}

/// The pinhole model with intrinsics and keypoints divided by the downscale factor, so that
/// the joint-BA term works in training pixels.
pub fn scaled_model(model: &SparseModel, downscale: u32) -> SparseModel {
    let s = f64::from(downscale.max(1));
    let mut out = model.clone();
    for camera in out.cameras.values_mut() {
        camera.width /= u64::from(downscale.max(1));
        camera.height /= u64::from(downscale.max(1));
        for p in &mut camera.params {
            *p /= s;
        }
    }
    for image in out.images.values_mut() {
        for p in &mut image.points2d {
            p.xy /= s;
        }
    }
    out
}

fn pose_metrics(
    ground_truth: &[(String, nalgebra::Isometry3<f64>)],
    estimate: &[(String, nalgebra::Isometry3<f64>)],
) -> Result<PoseComparison, TrainRunError> {
    compare_poses(ground_truth, estimate, &PoseMetricsOptions::default())
        .map_err(|e| TrainRunError::PoseMetrics(e.to_string()))
}

/// The input (pinhole) model with the trained poses and track points.
fn refined_model(model: &SparseModel, trainer: &Trainer<'_>) -> SparseModel {
    let mut out = model.clone();
    for (view, pose) in trainer.views().iter().zip(&trainer.state.cam_from_world) {
        if let Some(image) = out.images.get_mut(&view.image_id) {
            image.cam_from_world = *pose;
        }
    }
    for (id, xyz) in trainer
        .track_point_ids()
        .iter()
        .zip(&trainer.state.points_world)
    {
        if let Some(point) = out.points.get_mut(id) {
            point.xyz = *xyz;
        }
    }
    out
}
