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

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Isometry3, Vector3};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::adam::{AdamGpu, AdamState, AdamStep, LearningRates, LrSplit, NonFinite};
use super::checkpoint;
use super::joint_ba::{self, TrackObservations};
use super::loss::{psnr, ssim};
use super::loss_gpu::PhotometricLoss;
use super::mcmc;
use super::mcmc_gpu::{McmcKernels, NoiseDraw};
use super::pose_update::{PointAdam, PoseAdam};
use super::split::Split;
use super::views::TrainingView;
use crate::gpu::GpuContext;
use crate::splat::gaussians::Gaussians;
use crate::splat::gpu::layout::{SceneArrays, SceneBuffers, SH_STRIDE};
use crate::splat::gpu::raster::CotangentBuffers;
use crate::splat::gpu::renderer::GpuRenderer;

mod groups;
mod options;
mod phases;
mod resume;

use groups::{adam_states, group_buffer, group_values, GROUPS, GROUP_STRIDES};
pub use options::TrainOptions;
use phases::PhaseClock;
pub use phases::PhaseTimes;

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
        if t > self.state.pose_adam.options.start_step {
            let pose_lr_scale = self.state.pose_adam.options.lr_scale_at(t);
            self.state.pose_adam.step(
                &mut self.state.cam_from_world,
                &pose_grads,
                pose_lr_scale,
            )?;
        }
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

    /// Test hook (refactor guard): FNV-1a hashes of the last rendered RGBA image and of each
    /// gradient buffer (means, log-scales, quats, opacity logits, SH), of the poses and of the
    /// track points, bit for bit (one sync).
    #[doc(hidden)]
    pub fn fingerprint(&self) -> Result<Vec<u64>, TrainingError> {
        let n = self.state.scene.num_gaussians;
        let images = self.renderer.images();
        let mut reads: Vec<(&wgpu::Buffer, u64)> = vec![(images.rgba, images.rgba.size() / 4)];
        for g in 0..GROUPS.len() {
            reads.push((
                group_buffer(&self.state.grads, g),
                (n * GROUP_STRIDES[g]) as u64,
            ));
        }
        let raw = self
            .ctx
            .submit_and_read::<u32>(self.ctx.encoder("fingerprint"), &reads)?;
        let fnv = |words: &mut dyn Iterator<Item = u64>| {
            words.fold(0xcbf2_9ce4_8422_2325_u64, |h, w| {
                (h ^ w).wrapping_mul(0x0000_0100_0000_01b3)
            })
        };
        let mut out: Vec<u64> = raw
            .iter()
            .map(|words| fnv(&mut words.iter().map(|&w| u64::from(w))))
            .collect();
        out.push(fnv(&mut self.state.cam_from_world.iter().flat_map(|p| {
            let (q, t) = (p.rotation.coords, p.translation.vector);
            [q[0], q[1], q[2], q[3], t[0], t[1], t[2]].map(f64::to_bits)
        })));
        out.push(fnv(&mut self
            .state
            .points_world
            .iter()
            .flat_map(|x| [x[0], x[1], x[2]].map(f64::to_bits))));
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
}
