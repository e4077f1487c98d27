//! The joint training loop (GloSplat, SPEC §4): Gaussians trained on the GPU with L1 + SSIM and
//! MCMC densification, while the camera poses and the SfM track points (kept apart from the
//! Gaussians) follow the photometric pose gradient and a Huber reprojection loss.
//!
//! One step, for one training view:
//! 1. GPU: project, bin (one sync: the intersection count), rasterize;
//! 2. GPU: loss and its image gradient, render backward (scene and pose gradients), MCMC
//!    regularizer gradients, Adam on every Gaussian parameter group, MCMC noise on the means;
//!    one sync reads the 6-float pose gradient, the Adam non-finite flags and (when logged) the
//!    loss;
//! 3. CPU: L_BA and its gradients for every pose and track point; the view's photometric pose
//!    gradient is added to its pose's; Adam on poses (by composition, first pose fixed) and on
//!    track points.
//!
//! Every `refine_every` steps MCMC relocates and grows on the CPU (download, refine, upload).
//! Held-out views never enter the photometric loss; their poses follow L_BA only (see
//! [`super::split`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Isometry3, Vector3};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::adam::{AdamGpu, AdamOptions, AdamState, AdamStep, LearningRates, LrSplit, NonFinite};
use super::checkpoint::{self, Checkpoint, RngState, SceneAdamState, VecAdamState};
use super::joint_ba::{self, JointBaOptions, TrackObservations};
use super::loss::{psnr, ssim, LossOptions};
use super::loss_gpu::PhotometricLoss;
use super::mcmc::{self, McmcOptions};
use super::mcmc_gpu::{McmcKernels, NoiseDraw};
use super::pose_update::{PointAdam, PoseAdam, PoseAdamOptions};
use super::split::{Split, SplitOptions};
use super::views::TrainingView;
use crate::gpu::GpuContext;
use crate::splat::gaussians::Gaussians;
use crate::splat::gpu::layout::{SceneArrays, SceneBuffers, SH_STRIDE};
use crate::splat::gpu::raster::CotangentBuffers;
use crate::splat::gpu::renderer::GpuRenderer;
use crate::splat::reference::RenderOptions;

/// Options of a training run; defaults are 3DGS / gsplat's unless a field says otherwise.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrainOptions {
    /// Optimizer steps (3DGS trains 30k; a shorter default fits this machine's lavapipe).
    pub steps: u32,
    /// Seeds the view order, MCMC sampling and the mean noise.
    pub seed: u64,
    #[serde(skip)]
    pub render: RenderOptions,
    #[serde(skip)]
    pub loss: LossOptions,
    #[serde(skip)]
    pub adam: AdamOptions,
    #[serde(skip)]
    pub mcmc: McmcOptions,
    #[serde(skip)]
    pub joint_ba: JointBaOptions,
    #[serde(skip)]
    pub pose: PoseAdamOptions,
    #[serde(skip)]
    pub split: SplitOptions,
    /// `--no-joint-ba`: no L_BA; poses follow the photometric gradient alone.
    pub joint_ba_enabled: bool,
    /// `--merge-tracks` (SPEC §4 ablation): the track points ARE the centres of the Gaussians
    /// they were initialized from (track `k` ↔ Gaussian `k`, both in ascending Point3DId order)
    /// instead of separate parameters X_k. Each step the means are read back after the GPU Adam
    /// step, L_BA moves them on the CPU and they are written back, so the merged parameter
    /// follows both gradients. MCMC relocation may put another Gaussian into slot `k`; the
    /// track then follows that slot (its Huber loss bounds the pull of the jump).
    pub merge_tracks: bool,
    /// Scan the scene for non-finite parameters every this many steps (one download each; 0:
    /// only at checkpoints, which always scan). The renderer culls non-finite Gaussians, so a
    /// NaN parameter never shows up as a NaN gradient in Adam's flags; this scan finds it.
    pub finite_check_every: u32,
    /// The SH degree in use rises by one every this many steps up to the scene's (3DGS
    /// `oneupSHdegree` every 1000).
    pub sh_degree_interval: u32,
    /// Checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: u32,
    /// Log the loss every this many steps (each log costs nothing extra: it rides the step's
    /// sync).
    pub log_every: u32,
    /// `--eval-every`: evaluate the held-out views every this many steps (0: only at the end);
    /// the bar shows the last held-out PSNR and `metrics.json` the curve. Evaluation time is
    /// not training time (reported apart).
    pub eval_every: u32,
    /// `--bench`: wait for the GPU after the forward, the loss and the backward, so that
    /// [`PhaseTimes`] splits them (three more syncs per step; off for real runs).
    pub phase_syncs: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            steps: 3000,
            seed: 0,
            render: RenderOptions::default(),
            loss: LossOptions::default(),
            adam: AdamOptions::default(),
            mcmc: McmcOptions::default(),
            joint_ba: JointBaOptions::default(),
            pose: PoseAdamOptions::default(),
            split: SplitOptions::default(),
            joint_ba_enabled: true,
            merge_tracks: false,
            finite_check_every: 100,
            sh_degree_interval: 1000,
            checkpoint_every: 1000,
            log_every: 10,
            phase_syncs: false,
            eval_every: 0,
        }
    }
}

/// Failures of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    #[error("no training view: the model has {0} registered images")]
    NoViews(usize),
    #[error("the model has no 3D points to start the Gaussians from")]
    NoPoints,
    #[error(
        "non-finite gradient at step {step} in {group} (element {index}, Gaussian {gaussian}); \
         training stopped, the last good checkpoint is kept"
    )]
    NonFinite {
        step: u32,
        group: &'static str,
        index: u32,
        gaussian: u32,
    },
    #[error(
        "non-finite parameter at step {step} in {group} (element {index}, Gaussian {gaussian}); \
         training stopped, the last good checkpoint is kept"
    )]
    NonFiniteParameter {
        step: u32,
        group: &'static str,
        index: u32,
        gaussian: u32,
    },
    #[error(
        "--merge-tracks: the model has {points} track points but the scene only {gaussians} \
         Gaussians"
    )]
    MergeTracks { points: usize, gaussians: usize },
    #[error("non-finite pose gradient at step {step} (view {view}); training stopped")]
    NonFinitePose { step: u32, view: String },
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    Splat(#[from] crate::splat::gpu::error::SplatGpuError),
    #[error(transparent)]
    Kernel(#[from] super::TrainError),
    #[error(transparent)]
    JointBa(#[from] joint_ba::JointBaError),
    #[error(transparent)]
    PoseUpdate(#[from] super::pose_update::PoseUpdateError),
    #[error(transparent)]
    Mcmc(#[from] mcmc::McmcError),
    #[error(transparent)]
    Split(#[from] super::split::SplitError),
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error("checkpoint {}: {kind}", path.display())]
    Resume {
        path: PathBuf,
        kind: checkpoint::CheckpointErrorKind,
    },
}

/// The parameter groups in the scene layout, in Adam order.
const GROUPS: [&str; 5] = ["means", "log_scales", "quats", "opacity_logits", "sh"];

/// Per-view GPU data that does not change during training.
struct ViewBuffers {
    target: wgpu::Buffer,
}

/// Everything that changes during training (and goes into a checkpoint).
pub struct TrainState {
    pub step: u32,
    pub scene: SceneBuffers,
    pub grads: SceneBuffers,
    adam: Vec<AdamState>,
    pub sh_degree: usize,
    pub cam_from_world: Vec<Isometry3<f64>>,
    pub points_world: Vec<Vector3<f64>>,
    pub pose_adam: PoseAdam,
    pub point_adam: PointAdam,
    pub rng: ChaCha8Rng,
}

/// Evaluation of the held-out views.
#[derive(Clone, Debug, Default, Serialize)]
pub struct HeldOutMetrics {
    pub views: Vec<String>,
    pub psnr: Vec<f64>,
    pub ssim: Vec<f64>,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
}

/// Wall time per phase, seconds, summed over the steps.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseTimes {
    /// Projection, binning (its sync) and rasterization submit; with
    /// [`TrainOptions::phase_syncs`] also the rasterization itself.
    pub render_forward: f64,
    /// Loss, backward, regularizers, Adam, noise: encoded together, timed to their sync (without
    /// phase syncs this also holds the forward's rasterization, which runs in the same wait).
    pub loss_backward_adam: f64,
    /// With phase syncs only: the split of `loss_backward_adam` into the photometric loss and
    /// its image gradient, the renderer backward, and the regularizers + Adam + noise + reads.
    pub loss: Option<f64>,
    pub backward: Option<f64>,
    pub adam: Option<f64>,
    /// L_BA and the pose and track-point updates (CPU).
    pub bundle_adjustment: f64,
    pub densification: f64,
    pub checkpoints: f64,
}

/// Phase timing for [`TrainOptions::phase_syncs`]: each lap submits the phase's encoder and
/// waits for it; off, it does nothing (the phases share the step's one submit).
struct PhaseClock {
    on: bool,
    start: Instant,
}

impl PhaseClock {
    fn new(on: bool) -> Self {
        Self {
            on,
            start: Instant::now(),
        }
    }

    /// Ends the phase encoded so far in `encoder` (replaced by a fresh one), adding its time.
    fn lap(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        total: &mut Option<f64>,
    ) -> Result<(), crate::gpu::GpuError> {
        if self.on {
            let done = std::mem::replace(encoder, ctx.encoder("train step"));
            ctx.submit_and_wait(done)?;
            self.stop(total);
            self.start = Instant::now();
        }
        Ok(())
    }

    /// Adds the time since the last lap (the caller has waited for the phase).
    fn stop(&self, total: &mut Option<f64>) {
        if self.on {
            *total = Some(total.unwrap_or(0.0) + self.start.elapsed().as_secs_f64());
        }
    }
}

/// One training run over fixed views.
pub struct Trainer<'a> {
    ctx: &'a GpuContext,
    pub options: TrainOptions,
    views: Vec<TrainingView>,
    view_buffers: Vec<ViewBuffers>,
    pub split: Split,
    tracks: TrackObservations,
    lr: LearningRates,
    renderer: GpuRenderer,
    losses: Vec<((usize, usize), PhotometricLoss, wgpu::Buffer)>,
    zero_depth: wgpu::Buffer,
    zero_normal: wgpu::Buffer,
    adam: AdamGpu,
    mcmc_kernels: McmcKernels,
    pub state: TrainState,
    pub times: PhaseTimes,
    /// Loss of the last logged step.
    pub last_loss: Option<f32>,
}

/// 3DGS's scene extent: 1.1 × the largest distance of a camera centre from their mean
/// (`getNerfppNorm`), the scale of the means' learning rate.
pub fn scene_extent(cam_from_world: &[Isometry3<f64>]) -> f64 {
    let centres: Vec<Vector3<f64>> = cam_from_world
        .iter()
        .map(|p| p.inverse().translation.vector)
        .collect();
    let mean = centres.iter().sum::<Vector3<f64>>() / centres.len().max(1) as f64;
    let radius = centres
        .iter()
        .map(|c| (c - mean).norm())
        .fold(0.0, f64::max);
    if radius > 0.0 {
        1.1 * radius
    } else {
        1.0
    }
}

fn group_buffer(scene: &SceneBuffers, group: usize) -> &wgpu::Buffer {
    match group {
        0 => &scene.means,
        1 => &scene.log_scales,
        2 => &scene.quats,
        3 => &scene.opacity_logits,
        _ => &scene.sh,
    }
}

fn group_values(arrays: &mut SceneArrays, group: usize) -> &mut Vec<f32> {
    match group {
        0 => &mut arrays.means,
        1 => &mut arrays.log_scales,
        2 => &mut arrays.quats,
        3 => &mut arrays.opacity_logits,
        _ => &mut arrays.sh,
    }
}

const GROUP_STRIDES: [usize; 5] = [3, 3, 4, 1, SH_STRIDE];

fn adam_states(
    ctx: &GpuContext,
    n: usize,
    moments: Option<(&SceneArrays, &SceneArrays)>,
) -> Vec<AdamState> {
    (0..GROUPS.len())
        .map(|g| {
            let state = AdamState::new(ctx, (n * GROUP_STRIDES[g]) as u32);
            if let Some((m, v)) = moments {
                let (mut m, mut v) = (m.clone(), v.clone());
                let (mv, vv) = (group_values(&mut m, g), group_values(&mut v, g));
                if !mv.is_empty() {
                    ctx.queue()
                        .write_buffer(state.exp_avg(), 0, bytemuck::cast_slice(mv));
                    ctx.queue()
                        .write_buffer(state.exp_avg_sq(), 0, bytemuck::cast_slice(vv));
                }
            }
            state
        })
        .collect()
}

impl<'a> Trainer<'a> {
    /// A run over `views` (every registered image; the split is made here), starting from
    /// `gaussians` and the SfM poses and track points of `tracks` (same image order as `views`).
    pub fn new(
        ctx: &'a GpuContext,
        options: TrainOptions,
        views: Vec<TrainingView>,
        tracks: TrackObservations,
        gaussians: &Gaussians,
    ) -> Result<Self, TrainingError> {
        if views.is_empty() {
            return Err(TrainingError::NoViews(0));
        }
        if gaussians.is_empty() {
            return Err(TrainingError::NoPoints);
        }
        if options.merge_tracks && tracks.num_points() > gaussians.len() {
            return Err(TrainingError::MergeTracks {
                points: tracks.num_points(),
                gaussians: gaussians.len(),
            });
        }
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        let split = Split::by_name(&names, &options.split)?;
        let cam_from_world: Vec<Isometry3<f64>> = views.iter().map(|v| v.cam_from_world).collect();
        let lr = LearningRates::for_scene_extent(scene_extent(&cam_from_world));
        let renderer = GpuRenderer::new(ctx)?;
        let none = wgpu::BufferUsages::empty();
        let view_buffers = views
            .iter()
            .map(|v| ViewBuffers {
                target: ctx.storage_buffer_from_slice("train target", &v.target, none),
            })
            .collect();
        let mut losses: Vec<((usize, usize), PhotometricLoss, wgpu::Buffer)> = Vec::new();
        let mut max_pixels = 1;
        for v in &views {
            let size = (v.camera.width, v.camera.height);
            max_pixels = max_pixels.max(size.0 * size.1);
            if !losses.iter().any(|(s, _, _)| *s == size) {
                let loss = PhotometricLoss::with_options(
                    ctx,
                    size.0 as u32,
                    size.1 as u32,
                    &options.loss,
                )?;
                let grad = ctx.storage_buffer_zeroed(
                    "train image grad",
                    (size.0 * size.1 * 16) as u64,
                    none,
                );
                losses.push((size, loss, grad));
            }
        }
        let arrays = SceneArrays::from_gaussians(gaussians);
        let n = gaussians.len();
        let mut pose_adam = PoseAdam::new(views.len(), options.pose.clone());
        for (frozen, held) in pose_adam
            .frozen
            .iter_mut()
            .zip(split.frozen_poses(options.split.held_out_poses))
        {
            *frozen |= held;
        }
        let point_adam = PointAdam::new(
            tracks.num_points(),
            lr.track_points.init,
            Default::default(),
        );
        let state = TrainState {
            step: 0,
            scene: SceneBuffers::upload(ctx, "train scene", &arrays),
            grads: SceneBuffers::zeroed(ctx, "train grads", n),
            adam: adam_states(ctx, n, None),
            sh_degree: gaussians.sh_degree,
            cam_from_world,
            points_world: tracks.initial_points_world.clone(),
            pose_adam,
            point_adam,
            rng: ChaCha8Rng::seed_from_u64(options.seed),
        };
        Ok(Self {
            ctx,
            view_buffers,
            split,
            lr,
            renderer,
            losses,
            zero_depth: ctx.storage_buffer_zeroed("zero depth cot", (max_pixels * 8) as u64, none),
            zero_normal: ctx.storage_buffer_zeroed(
                "zero normal cot",
                (max_pixels * 16) as u64,
                none,
            ),
            adam: AdamGpu::with_options(ctx, options.adam)?,
            mcmc_kernels: McmcKernels::new(ctx)?,
            tracks,
            views,
            options,
            state,
            times: PhaseTimes::default(),
            last_loss: None,
        })
    }

    pub fn views(&self) -> &[TrainingView] {
        &self.views
    }

    /// Ids of the track points, in `state.points_world` order.
    pub fn track_point_ids(&self) -> &[crate::ids::Point3DId] {
        &self.tracks.point_ids
    }

    pub fn num_gaussians(&self) -> usize {
        self.state.scene.num_gaussians
    }

    /// The training view of 1-based step `t`: epochs are seeded permutations of the training
    /// views, a pure function of (seed, t) so that a resumed run takes the same views.
    fn view_of_step(&self, t: u32) -> usize {
        let train = &self.split.train;
        let epoch = u64::from(t - 1) / train.len() as u64;
        let mut order = train.clone();
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.options.seed ^ epoch.wrapping_mul(0x9e37_79b9));
        order.shuffle(&mut rng);
        order[(t as usize - 1) % train.len()]
    }

    /// One optimizer step (module docs).
    pub fn step(&mut self) -> Result<(), TrainingError> {
        let ctx = self.ctx;
        let t = self.state.step + 1;
        let view = self.view_of_step(t);
        let camera = self.views[view].camera;
        let mut render = self.options.render.clone();
        let interval = self.options.sh_degree_interval.max(1);
        render.max_sh_degree = ((t - 1) / interval) as usize;

        let start = Instant::now();
        self.renderer.forward(
            ctx,
            &self.state.scene,
            self.state.sh_degree,
            &self.state.cam_from_world[view],
            &camera,
            &render,
        )?;
        let phase_syncs = self.options.phase_syncs;
        if phase_syncs {
            ctx.submit_and_wait(ctx.encoder("phase sync: rasterization"))?;
        }
        self.times.render_forward += start.elapsed().as_secs_f64();

        let start = Instant::now();
        let want_loss = t == 1 || t % self.options.log_every.max(1) == 0;
        let size = (camera.width, camera.height);
        let (_, loss, grad_image) = self
            .losses
            .iter()
            .find(|(s, _, _)| *s == size)
            .expect("a loss kernel for every view size (made in new)");
        let mut encoder = ctx.encoder("train step");
        loss.encode(
            &mut encoder,
            self.renderer.images().rgba,
            &self.view_buffers[view].target,
            grad_image,
            want_loss,
        )?;
        let mut clock = PhaseClock::new(phase_syncs);
        clock.lap(ctx, &mut encoder, &mut self.times.loss)?;
        self.renderer.encode_backward(
            ctx,
            &mut encoder,
            &self.state.scene,
            CotangentBuffers {
                rgba: grad_image,
                depth: &self.zero_depth,
                normal: &self.zero_normal,
            },
            &self.state.grads,
        )?;
        clock.lap(ctx, &mut encoder, &mut self.times.backward)?;
        self.mcmc_kernels.encode_regularizer_grads(
            ctx,
            &mut encoder,
            &self.state.scene,
            &self.state.grads,
            &self.options.mcmc,
        );
        let lr_means = self.lr.means_lr_at(t);
        let rates = [
            lr_means,
            self.lr.scales,
            self.lr.rotations,
            self.lr.opacities,
            self.lr.sh_dc,
        ];
        for (g, &lr) in rates.iter().enumerate() {
            let step = AdamStep { step: t, lr };
            let params = group_buffer(&self.state.scene, g);
            let grads = group_buffer(&self.state.grads, g);
            if g == 4 {
                // SH: the DC coefficients (first 3 of each 48) at `sh_dc`, the rest at `sh_rest`.
                let split = LrSplit {
                    period: SH_STRIDE as u32,
                    head: 3,
                    tail_lr: self.lr.sh_rest,
                };
                self.adam.encode_step_split(
                    ctx,
                    &mut encoder,
                    params,
                    grads,
                    &self.state.adam[g],
                    step,
                    split,
                )?;
            } else {
                self.adam.encode_step(
                    ctx,
                    &mut encoder,
                    params,
                    grads,
                    &self.state.adam[g],
                    step,
                )?;
            }
        }
        self.mcmc_kernels.encode_perturb_means(
            ctx,
            &mut encoder,
            &self.state.scene,
            &self.state.grads,
            NoiseDraw {
                seed: self.options.seed as u32,
                step: t,
                lr_means,
            },
            &self.options.mcmc,
        );
        let mut reads: Vec<(&wgpu::Buffer, u64)> = vec![(self.renderer.pose_grad_buffer(), 6)];
        for state in &self.state.adam {
            reads.push((state.flags_buffer(), 3));
        }
        if want_loss {
            reads.push((loss.value_buffer(), 1));
        }
        let merged = self.options.merge_tracks && self.options.joint_ba_enabled;
        let num_means = 3 * self.state.scene.num_gaussians as u64;
        if merged {
            reads.push((&self.state.scene.means, num_means));
        }
        let mut raw = ctx.submit_and_read::<u32>(encoder, &reads)?;
        let mut means: Vec<f32> = if merged {
            raw.pop()
                .unwrap_or_default()
                .into_iter()
                .map(f32::from_bits)
                .collect()
        } else {
            Vec::new()
        };
        clock.stop(&mut self.times.adam);
        self.times.loss_backward_adam += start.elapsed().as_secs_f64();
        for (g, flags) in raw[1..1 + GROUPS.len()].iter().enumerate() {
            if let Some(NonFinite { first_index, .. }) = AdamState::decode_flags(flags) {
                return Err(TrainingError::NonFinite {
                    step: t,
                    group: GROUPS[g],
                    index: first_index,
                    gaussian: first_index / GROUP_STRIDES[g] as u32,
                });
            }
        }
        if want_loss {
            self.last_loss = raw
                .last()
                .and_then(|v| v.first())
                .map(|&b| f32::from_bits(b));
        }
        let photometric_pose: [f64; 6] =
            std::array::from_fn(|k| f32::from_bits(raw[0].get(k).copied().unwrap_or(0)) as f64);

        let start = Instant::now();
        if merged {
            self.points_from_means(&means);
        }
        self.update_poses_and_tracks(t, view, photometric_pose)?;
        if merged {
            for (k, x) in self.state.points_world.iter().enumerate() {
                for c in 0..3 {
                    means[3 * k + c] = x[c] as f32;
                }
            }
            ctx.queue()
                .write_buffer(&self.state.scene.means, 0, bytemuck::cast_slice(&means));
        }
        self.times.bundle_adjustment += start.elapsed().as_secs_f64();

        self.state.step = t;
        if mcmc::should_refine(u64::from(t), &self.options.mcmc) {
            let start = Instant::now();
            self.refine()?;
            self.times.densification += start.elapsed().as_secs_f64();
        }
        let every = self.options.finite_check_every;
        if every > 0 && t % every == 0 {
            let scene = self.state.scene.download(ctx)?;
            self.check_finite(&scene)?;
        }
        Ok(())
    }

    /// `--merge-tracks`: X_k ← the mean of Gaussian `k` (`means` packed xyz).
    fn points_from_means(&mut self, means: &[f32]) {
        for (k, x) in self.state.points_world.iter_mut().enumerate() {
            if let Some(m) = means.get(3 * k..3 * k + 3) {
                *x = Vector3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
            }
        }
    }

    /// The first non-finite scene parameter, as an error naming the step and the group.
    fn check_finite(&self, scene: &SceneArrays) -> Result<(), TrainingError> {
        let groups = [
            &scene.means,
            &scene.log_scales,
            &scene.quats,
            &scene.opacity_logits,
            &scene.sh,
        ];
        for (g, values) in groups.iter().enumerate() {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(TrainingError::NonFiniteParameter {
                    step: self.state.step,
                    group: GROUPS[g],
                    index: index as u32,
                    gaussian: (index / GROUP_STRIDES[g]) as u32,
                });
            }
        }
        Ok(())
    }

    /// Test hook (fault injection): sets element `index` of parameter group `group` (one of
    /// "means", "log_scales", "quats", "opacity_logits", "sh") on the GPU.
    #[doc(hidden)]
    pub fn set_parameter(&mut self, group: &str, index: usize, value: f32) -> bool {
        let Some(g) = GROUPS.iter().position(|name| *name == group) else {
            return false;
        };
        if index >= self.state.scene.num_gaussians * GROUP_STRIDES[g] {
            return false;
        }
        let buffer = group_buffer(&self.state.scene, g);
        self.ctx
            .queue()
            .write_buffer(buffer, (index * 4) as u64, bytemuck::bytes_of(&value));
        true
    }

    fn update_poses_and_tracks(
        &mut self,
        t: u32,
        view: usize,
        photometric_pose: [f64; 6],
    ) -> Result<(), TrainingError> {
        if !photometric_pose.iter().all(|v| v.is_finite()) {
            return Err(TrainingError::NonFinitePose {
                step: t,
                view: self.views[view].name.clone(),
            });
        }
        let use_ba = self.options.joint_ba_enabled && !self.tracks.observations.is_empty();
        let mut pose_grads = vec![[0.0; 6]; self.views.len()];
        let mut point_grads = None;
        if use_ba {
            let ba = joint_ba::evaluate(
                &self.tracks,
                &self.state.cam_from_world,
                &self.state.points_world,
                &self.options.joint_ba,
            )?;
            pose_grads = ba.grad_cam_from_world;
            point_grads = Some(ba.grad_points_world);
        }
        for (g, p) in pose_grads[view].iter_mut().zip(photometric_pose) {
            *g += p;
        }
        let pose_lr_scale = self.state.pose_adam.options.lr_scale_at(t);
        self.state
            .pose_adam
            .step(&mut self.state.cam_from_world, &pose_grads, pose_lr_scale)?;
        if let Some(grads) = point_grads {
            let schedule = self.lr.track_points;
            let scale = schedule.lr_at(t) / schedule.init.max(f64::MIN_POSITIVE);
            self.state
                .point_adam
                .step(&mut self.state.points_world, &grads, scale)?;
        }
        Ok(())
    }

    /// Downloads the scene and Adam moments, relocates and grows (MCMC), uploads them again.
    fn refine(&mut self) -> Result<(), TrainingError> {
        let ctx = self.ctx;
        let (mut scene, mut m, mut v) = self.download_scene_and_moments()?;
        let report = mcmc::refine(&mut scene, &self.options.mcmc, &mut self.state.rng)?;
        mcmc::reset_moments(&mut m, &report)?;
        mcmc::reset_moments(&mut v, &report)?;
        let n = report.num_gaussians();
        self.state.scene = SceneBuffers::upload(ctx, "train scene", &scene);
        self.state.grads = SceneBuffers::zeroed(ctx, "train grads", n);
        self.state.adam = adam_states(ctx, n, Some((&m, &v)));
        if self.options.merge_tracks && self.options.joint_ba_enabled {
            self.points_from_means(&scene.means);
        }
        Ok(())
    }

    fn download_scene_and_moments(
        &self,
    ) -> Result<(SceneArrays, SceneArrays, SceneArrays), TrainingError> {
        let scene = self.state.scene.download(self.ctx)?;
        let mut reads = Vec::new();
        for state in &self.state.adam {
            reads.push((state.exp_avg(), u64::from(state.len())));
            reads.push((state.exp_avg_sq(), u64::from(state.len())));
        }
        let raw = self
            .ctx
            .submit_and_read::<f32>(self.ctx.encoder("moments download"), &reads)?;
        let (mut m, mut v) = (SceneArrays::default(), SceneArrays::default());
        for g in 0..GROUPS.len() {
            *group_values(&mut m, g) = raw[2 * g].clone();
            *group_values(&mut v, g) = raw[2 * g + 1].clone();
        }
        Ok((scene, m, v))
    }

    /// PSNR and SSIM of the held-out views at their current poses.
    pub fn evaluate_held_out(&mut self) -> Result<HeldOutMetrics, TrainingError> {
        let mut out = HeldOutMetrics::default();
        let mut render = self.options.render.clone();
        render.max_sh_degree = self.state.sh_degree;
        for &i in &self.split.test.clone() {
            let v = &self.views[i];
            self.renderer.forward(
                self.ctx,
                &self.state.scene,
                self.state.sh_degree,
                &self.state.cam_from_world[i],
                &v.camera,
                &render,
            )?;
            let images = self.renderer.read_images(self.ctx)?;
            let rendered: Vec<[f64; 3]> = images
                .rgba
                .iter()
                .map(|c| [0, 1, 2].map(|k| (c[k] as f64).clamp(0.0, 1.0)))
                .collect();
            let target: Vec<[f64; 3]> = v
                .target
                .iter()
                .map(|c| [c[0] as f64, c[1] as f64, c[2] as f64])
                .collect();
            let (w, h) = (v.camera.width, v.camera.height);
            out.views.push(v.name.clone());
            out.psnr.push(psnr(&rendered, &target, w, h)?);
            out.ssim.push(ssim(&rendered, &target, w, h)?);
        }
        let n = out.psnr.len().max(1) as f64;
        out.mean_psnr = out.psnr.iter().sum::<f64>() / n;
        out.mean_ssim = out.ssim.iter().sum::<f64>() / n;
        Ok(out)
    }

    /// The scene as it stands (one sync).
    pub fn gaussians(&self) -> Result<Gaussians, TrainingError> {
        Ok(self
            .state
            .scene
            .download(self.ctx)?
            .to_gaussians(self.state.sh_degree))
    }

    /// Hash of the options that shape the trajectory: the step count, checkpoint, log,
    /// evaluation and finite-check intervals and the phase syncs are left out, so a run of N/2
    /// steps resumes to N.
    fn options_hash(&self) -> u64 {
        let defaults = TrainOptions::default();
        let trajectory = TrainOptions {
            steps: defaults.steps,
            checkpoint_every: defaults.checkpoint_every,
            log_every: defaults.log_every,
            finite_check_every: defaults.finite_check_every,
            eval_every: defaults.eval_every,
            phase_syncs: defaults.phase_syncs,
            ..self.options.clone()
        };
        let canonical = serde_json::to_vec(&trajectory).unwrap_or_default();
        checkpoint::options_hash(&canonical)
    }

    /// Everything needed to resume.
    pub fn checkpoint(&self) -> Result<Checkpoint, TrainingError> {
        let (scene, m, v) = self.download_scene_and_moments()?;
        self.check_finite(&scene)?;
        Ok(Checkpoint {
            step: u64::from(self.state.step),
            options_hash: self.options_hash(),
            sh_degree: self.state.sh_degree as u32,
            scene,
            scene_adam: SceneAdamState {
                step: u64::from(self.state.step),
                m,
                v,
            },
            image_ids: self.views.iter().map(|v| v.image_id).collect(),
            cam_from_world: self.state.cam_from_world.clone(),
            pose_adam: VecAdamState::capture(&self.state.pose_adam.adam),
            pose_frozen: self.state.pose_adam.frozen.clone(),
            point_ids: self.tracks.point_ids.clone(),
            points_world: self.state.points_world.clone(),
            point_adam: VecAdamState::capture(&self.state.point_adam.adam),
            rng: RngState::capture(&self.state.rng),
        })
    }

    /// Writes a checkpoint atomically.
    pub fn save_checkpoint(&mut self, path: &Path) -> Result<(), TrainingError> {
        let start = Instant::now();
        checkpoint::save(path, &self.checkpoint()?)?;
        self.times.checkpoints += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Restores the state saved in `path` (made by a run with the same options and views).
    pub fn resume_from(&mut self, path: &Path) -> Result<(), TrainingError> {
        let ckpt = checkpoint::load(path)?;
        let resume_err = |kind| TrainingError::Resume {
            path: path.to_path_buf(),
            kind,
        };
        ckpt.check_options(self.options_hash())
            .map_err(resume_err)?;
        let ids: Vec<_> = self.views.iter().map(|v| v.image_id).collect();
        if ckpt.image_ids != ids || ckpt.point_ids != self.tracks.point_ids {
            return Err(resume_err(checkpoint::CheckpointErrorKind::Inconsistent(
                "images or track points differ from this run's model".to_string(),
            )));
        }
        let ctx = self.ctx;
        let n = ckpt.scene.opacity_logits.len();
        self.state.step = ckpt.step as u32;
        self.state.sh_degree = ckpt.sh_degree as usize;
        self.state.scene = SceneBuffers::upload(ctx, "train scene", &ckpt.scene);
        self.state.grads = SceneBuffers::zeroed(ctx, "train grads", n);
        self.state.adam = adam_states(ctx, n, Some((&ckpt.scene_adam.m, &ckpt.scene_adam.v)));
        self.state.cam_from_world = ckpt.cam_from_world;
        self.state.pose_adam.adam = ckpt.pose_adam.restore(self.state.pose_adam.options.adam);
        self.state.pose_adam.frozen = ckpt.pose_frozen;
        self.state.points_world = ckpt.points_world;
        self.state.point_adam.adam = ckpt.point_adam.restore(self.state.point_adam.adam.params);
        self.state.rng = ckpt.rng.restore();
        Ok(())
    }
}
