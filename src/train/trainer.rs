//! The joint training loop (GloSplat, SPEC §4): Gaussians trained on the GPU with L1 + SSIM and
//! MCMC densification, while the camera poses and the SfM track points (kept apart from the
//! Gaussians) follow the photometric pose gradient and a Huber reprojection loss.
//!
//! The parameters are a table of groups ([`super::params`], on the GPU as [`ParamBuffers`]);
//! the losses are an ordered list of terms ([`terms`]). One step, for one training view:
//! 1. GPU: project, bin (one sync: the intersection count), rasterize;
//! 2. GPU: the image terms (L1 + SSIM) write image cotangents, the render backward turns them
//!    into Gaussian and pose gradients, the parameter terms (MCMC regularizers) add theirs, Adam
//!    steps every group, MCMC noise moves the means; one sync reads back by name the 6-float
//!    pose gradient, Adam's non-finite flags and (when logged) the terms' values;
//! 3. CPU: the host terms (L_BA) add pose and track-point gradients; the view's photometric pose
//!    gradient is added to its pose's; Adam on poses (by composition, first pose fixed) and on
//!    track points.
//!
//! Every `refine_every` steps MCMC relocates and grows on the CPU (download, refine, upload).
//! Held-out views never enter the photometric loss; their poses follow L_BA only (see
//! [`super::split`]).

use std::time::Instant;

use nalgebra::{Isometry3, Vector3};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::adam::{AdamGpu, LearningRates};
use super::joint_ba::TrackObservations;
use super::mcmc;
use super::mcmc_gpu::McmcKernels;
use super::params::{ParamArrays, ParamGroup, GAUSSIAN_GROUPS};
use super::pose_update::{PointAdam, PoseAdam};
use super::split::Split;
use super::views::TrainingView;
use crate::gpu::GpuContext;
use crate::splat::gaussians::Gaussians;
use crate::splat::gpu::layout::SceneArrays;
use crate::splat::gpu::renderer::GpuRenderer;

mod builtin_terms;
mod error;
mod groups;
mod inspect;
mod options;
mod phases;
mod resume;
pub mod terms;
mod update;

pub use builtin_terms::{JointBa, McmcRegularizers, Photometric};
pub use error::TrainingError;
pub use groups::ParamBuffers;
pub use inspect::HeldOutMetrics;
pub use options::TrainOptions;
use phases::PhaseClock;
pub use phases::PhaseTimes;
use terms::{add_term_time, GpuInputs, ImageCotangents, ReadResults, Readbacks, Term, TermStage};

/// Readback names of the step's own buffers (the terms read theirs under their names).
const POSE_GRAD: &str = "pose_grad";
const MERGED_MEANS: &str = "merged_means";

/// Everything that changes during training (and goes into a checkpoint).
pub struct TrainState {
    pub step: u32,
    pub params: ParamBuffers,
    pub sh_degree: usize,
    pub cam_from_world: Vec<Isometry3<f64>>,
    pub points_world: Vec<Vector3<f64>>,
    pub pose_adam: PoseAdam,
    pub point_adam: PointAdam,
    pub rng: ChaCha8Rng,
}

/// One training run over fixed views.
pub struct Trainer<'a> {
    ctx: &'a GpuContext,
    pub options: TrainOptions,
    /// Options of the run beyond the trainer's (views, initialization), recorded in
    /// checkpoints so that a resume can refuse a changed one ([`Self::record_options`]).
    recorded: serde_json::Map<String, serde_json::Value>,
    views: Vec<TrainingView>,
    targets: Vec<wgpu::Buffer>,
    pub split: Split,
    tracks: TrackObservations,
    lr: LearningRates,
    renderer: GpuRenderer,
    cotangents: ImageCotangents,
    terms: Vec<Box<dyn Term>>,
    adam: AdamGpu,
    noise: McmcKernels,
    pub state: TrainState,
    pub times: PhaseTimes,
    /// Loss of the last logged step (the photometric term's value).
    pub last_loss: Option<f32>,
}

/// 3DGS's scene extent: 1.1 × the largest distance of a camera centre from their mean
/// (`getNerfppNorm`), the scale of the means' learning rate.
pub fn scene_extent(cam_from_world: &[Isometry3<f64>]) -> f64 {
    let radius = crate::geometry::camera_radius(cam_from_world);
    if radius > 0.0 {
        1.1 * radius
    } else {
        1.0
    }
}

/// The distinct view sizes, in first-seen order.
fn view_sizes(views: &[TrainingView]) -> Vec<(usize, usize)> {
    let mut sizes: Vec<(usize, usize)> = Vec::new();
    for v in views {
        let size = (v.camera.width, v.camera.height);
        if !sizes.contains(&size) {
            sizes.push(size);
        }
    }
    sizes
}

fn image_cotangents(ctx: &GpuContext, sizes: &[(usize, usize)]) -> ImageCotangents {
    let none = wgpu::BufferUsages::empty();
    let max_pixels = sizes.iter().map(|s| s.0 * s.1).max().unwrap_or(1).max(1);
    ImageCotangents {
        rgba: sizes
            .iter()
            .map(|&s| {
                let bytes = (s.0 * s.1 * 16) as u64;
                (
                    s,
                    ctx.storage_buffer_zeroed("train image grad", bytes, none),
                )
            })
            .collect(),
        depth: ctx.storage_buffer_zeroed("depth cot", (max_pixels * 8) as u64, none),
        normal: ctx.storage_buffer_zeroed("normal cot", (max_pixels * 16) as u64, none),
    }
}

/// The default terms of a run with `options`, in step order.
fn default_terms(
    ctx: &GpuContext,
    sizes: &[(usize, usize)],
    options: &TrainOptions,
) -> Result<Vec<Box<dyn Term>>, TrainingError> {
    let mut terms: Vec<Box<dyn Term>> = vec![
        Box::new(Photometric::new(ctx, sizes, &options.loss)?),
        Box::new(McmcRegularizers::new(ctx, &options.mcmc)?),
    ];
    if options.joint_ba_enabled {
        terms.push(Box::new(JointBa::new(&options.joint_ba)));
    }
    Ok(terms)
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
        let none = wgpu::BufferUsages::empty();
        let targets = views
            .iter()
            .map(|v| ctx.storage_buffer_from_slice("train target", &v.target, none))
            .collect();
        let sizes = view_sizes(&views);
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
        let arrays = ParamArrays::from_scene(SceneArrays::from_gaussians(gaussians));
        let state = TrainState {
            step: 0,
            params: ParamBuffers::upload(ctx, &arrays, None)?,
            sh_degree: gaussians.sh_degree,
            cam_from_world,
            points_world: tracks.initial_points_world.clone(),
            pose_adam,
            point_adam,
            rng: ChaCha8Rng::seed_from_u64(options.seed),
        };
        Ok(Self {
            ctx,
            recorded: serde_json::Map::new(),
            targets,
            split,
            lr,
            renderer: GpuRenderer::new(ctx)?,
            cotangents: image_cotangents(ctx, &sizes),
            terms: default_terms(ctx, &sizes, &options)?,
            adam: AdamGpu::with_options(ctx, options.adam)?,
            noise: McmcKernels::new(ctx)?,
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
        self.state.params.num_gaussians
    }

    /// The parameter groups, in table order.
    pub fn groups(&self) -> &[ParamGroup] {
        &self.state.params.groups
    }

    /// The terms' names, in step order.
    pub fn term_names(&self) -> Vec<&'static str> {
        self.terms.iter().map(|t| t.name()).collect()
    }

    /// Records `value` under `key` with the options a checkpoint keeps (a resume refuses a
    /// change, [`resume`]).
    pub fn record_options(&mut self, key: &str, value: serde_json::Value) {
        self.recorded.insert(key.to_string(), value);
    }

    /// Appends a parameter group with `values` (`stride` per Gaussian); before the first step.
    pub fn add_group(&mut self, group: ParamGroup, values: Vec<f32>) -> Result<(), TrainingError> {
        if self.state.step > 0 {
            return Err(TrainingError::AfterStart(self.state.step));
        }
        if self.groups().iter().any(|g| g.name == group.name) {
            return Err(TrainingError::DuplicateGroup(group.name));
        }
        let mut arrays = self.state.params.download(self.ctx)?;
        arrays.push(group, values);
        self.state.params = ParamBuffers::upload(self.ctx, &arrays, None)?;
        Ok(())
    }

    /// Appends a term after the default ones of its stage; before the first step.
    pub fn add_term(&mut self, term: Box<dyn Term>) -> Result<(), TrainingError> {
        if self.state.step > 0 {
            return Err(TrainingError::AfterStart(self.state.step));
        }
        self.terms.push(term);
        self.terms.sort_by_key(|t| t.stage());
        Ok(())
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
        let t = self.state.step + 1;
        let view = self.view_of_step(t);
        self.render_forward(t, view)?;
        let start = Instant::now();
        let mut results = self.encode_gpu_step(t, view)?;
        self.times.loss_backward_adam += start.elapsed().as_secs_f64();
        self.check_adam_flags(t, &results)?;
        if let Some(loss) = results.scalar(Photometric::NAME) {
            self.last_loss = Some(loss);
        }
        let photometric_pose: [f64; 6] = std::array::from_fn(|k| {
            let word = results.words(POSE_GRAD).and_then(|w| w.get(k));
            f32::from_bits(word.copied().unwrap_or(0)) as f64
        });
        let merged = results.take(MERGED_MEANS);
        let start = Instant::now();
        self.host_stage(t, view, photometric_pose, merged)?;
        self.times.bundle_adjustment += start.elapsed().as_secs_f64();

        self.state.step = t;
        if mcmc::should_refine(u64::from(t), &self.options.mcmc) {
            let start = Instant::now();
            self.refine()?;
            self.times.densification += start.elapsed().as_secs_f64();
        }
        let every = self.options.finite_check_every;
        if every > 0 && t % every == 0 {
            let params = self.state.params.download(self.ctx)?;
            self.check_finite(&params)?;
        }
        Ok(())
    }

    /// Projection, binning and rasterization of step `t`'s view.
    fn render_forward(&mut self, t: u32, view: usize) -> Result<(), TrainingError> {
        let mut render = self.options.render.clone();
        let interval = self.options.sh_degree_interval.max(1);
        render.max_sh_degree = ((t - 1) / interval) as usize;
        let start = Instant::now();
        self.renderer.forward(
            self.ctx,
            &self.state.params.scene,
            self.state.sh_degree,
            &self.state.cam_from_world[view],
            &self.views[view].camera,
            &render,
        )?;
        if self.options.phase_syncs {
            let ctx = self.ctx;
            ctx.submit_and_wait(ctx.encoder("phase sync: rasterization"))?;
        }
        self.times.render_forward += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// The GPU half of step `t` (image terms, backward, parameter terms, Adam, noise) up to its
    /// one sync; returns the readbacks.
    fn encode_gpu_step(&mut self, t: u32, view: usize) -> Result<ReadResults, TrainingError> {
        let ctx = self.ctx;
        let camera = &self.views[view].camera;
        let size = (camera.width, camera.height);
        let params = &self.state.params;
        let inputs = GpuInputs {
            ctx,
            stage: TermStage::Image,
            step: t,
            view,
            camera,
            cam_from_world: &self.state.cam_from_world,
            scene_sh_degree: self.state.sh_degree,
            render: &self.options.render,
            rendered: self.renderer.images(),
            target: &self.targets[view],
            cotangents: self.cotangents.for_size(size)?,
            params,
            log: t == 1 || t % self.options.log_every.max(1) == 0,
        };
        let active: Vec<&dyn Term> = self
            .terms
            .iter()
            .map(|t| t.as_ref())
            .filter(|term| term.schedule().is_active(t))
            .collect();
        let mut encoder = ctx.encoder("train step");
        let mut reads = Readbacks::default();
        let mut clock = PhaseClock::new(self.options.phase_syncs);
        if active.iter().any(|term| term.writes_depth_normal()) {
            encoder.clear_buffer(&self.cotangents.depth, 0, None);
            encoder.clear_buffer(&self.cotangents.normal, 0, None);
        }
        // Groups the backward does not write start every step at zero.
        for g in GAUSSIAN_GROUPS.len()..params.groups.len() {
            encoder.clear_buffer(&params.grads[g], 0, None);
        }
        let mut term_times = Vec::new();
        let mut stage = |stage, encoder: &mut _, reads: &mut _, clock: &mut _| {
            encode_terms(
                &active,
                stage,
                &inputs,
                encoder,
                reads,
                clock,
                &mut term_times,
            )
        };
        stage(TermStage::Image, &mut encoder, &mut reads, &mut clock)?;
        self.renderer.encode_backward(
            ctx,
            &mut encoder,
            &params.scene,
            inputs.cotangents,
            &params.scene_grads,
        )?;
        let mut backward = None;
        clock.lap(ctx, &mut encoder, &mut backward)?;
        stage(TermStage::Parameters, &mut encoder, &mut reads, &mut clock)?;
        self.encode_optimizer(t, &mut encoder, &mut reads)?;
        let results = reads.submit(ctx, encoder)?;
        let mut adam = None;
        clock.stop(&mut adam);
        self.times.add_phases(backward, adam);
        for (name, seconds) in term_times {
            if let Some(seconds) = seconds {
                add_term_time(&mut self.times.terms, name, seconds);
            }
        }
        Ok(results)
    }
}

/// Encodes the active terms of `stage` in order, each timed with phase syncs.
fn encode_terms<'a>(
    active: &[&'a dyn Term],
    stage: TermStage,
    inputs: &GpuInputs<'a>,
    encoder: &mut wgpu::CommandEncoder,
    reads: &mut Readbacks<'a>,
    clock: &mut PhaseClock,
    times: &mut Vec<(&'static str, Option<f64>)>,
) -> Result<(), TrainingError> {
    let inputs = GpuInputs { stage, ..*inputs };
    for term in active.iter().filter(|term| term.runs_in(stage)) {
        term.encode(&inputs, encoder, reads)?;
        let mut seconds = None;
        clock.lap(inputs.ctx, encoder, &mut seconds)?;
        times.push((term.name(), seconds));
    }
    Ok(())
}
