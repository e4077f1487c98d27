//! [`MeshLoop`]: the mesh phase as a trainer term. On each of its steps, for the step's view:
//! 1. read back the Gaussians' geometry, the SDF logits and the splats' median depth (one
//!    sync; the forward was submitted before the terms run);
//! 2. at the phase's start, every `delaunay_every` steps and after an MCMC refinement: choose
//!    the used Gaussians and tetrahedralize their pivots; at the start and every
//!    `sdf_reset_every` steps until the reset stop: reset the SDF logits by TSDF fusion of
//!    every training view's median depth (rendered here with the current Gaussians);
//! 3. pivots and marching tets on the CPU ([`super::chain`]), the mesh rasterized in wgpu
//!    (one sync), L_MD + L_MN and their cotangents on the CPU, the rasterizer's backward in wgpu
//!    (one sync), the smoothers' gradients on the vertices, and the chain's backward to the
//!    Gaussians and the SDF;
//! 4. the splats' side: the median-depth cotangent is added into the image cotangents (the
//!    render backward carries it to the Gaussians); after the backward, the pivot and SDF
//!    gradients are added into the groups' gradients ([`AddAssign`]), and Adam steps them all.

use std::cell::RefCell;
use std::time::Instant;

use nalgebra::Isometry3;
use serde::Serialize;

use super::chain::{self, Geometry, PivotSet};
use super::MeshLoopOptions;
use crate::gpu::add_assign::AddAssign;
use crate::gpu::GpuContext;
use crate::mesh::delaunay::Tetrahedralizer;
use crate::mesh::raster::gpu::{
    BackwardOptions, MeshCotangents, MeshRasterFrame, MeshRasterKernels, MeshView, UploadedMesh,
    Visibility,
};
use crate::mesh::raster::{MeshLossOptions, MeshRasterOptions};
use crate::splat::camera::Pinhole;
use crate::splat::gpu::renderer::GpuRenderer;
use crate::surface::SurfaceView;
use crate::train::mcmc::{self, McmcOptions};
use crate::train::params::{LrRule, ParamGroup, Relocation, LOG_SCALES, MEANS, QUATS};
use crate::train::trainer::terms::{GpuInputs, Readbacks, Schedule, Term, TermStage};
use crate::train::trainer::TrainingError;

/// The SDF logits' group name (9 per Gaussian, [`crate::mesh::pivots::gaussian_pivots`] order).
pub const SDF_LOGITS: &str = "sdf_logits";

/// The SDF logits' parameter group: a copy made by MCMC sits where its source is, so it takes
/// the source's SDF.
pub fn sdf_group(options: &MeshLoopOptions) -> ParamGroup {
    ParamGroup {
        name: SDF_LOGITS,
        stride: crate::mesh::pivots::PIVOTS_PER_GAUSSIAN,
        lr: LrRule::Constant(options.sdf_lr),
        relocation: Relocation::Copy,
    }
}

/// What the phase did, for `metrics.json` and the `--bench` table.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MeshLoopStats {
    pub mesh_steps: u32,
    pub delaunays: u32,
    pub sdf_resets: u32,
    /// Mesh steps whose mesh had no face (nothing to render).
    pub empty_steps: u32,
    pub pivots: usize,
    pub tets: usize,
    pub vertices: usize,
    pub faces: usize,
    /// The last mesh step's losses.
    pub depth_loss: f64,
    pub normal_loss: f64,
    pub smoothing_loss: f64,
    /// Fraction of the last view's pixels the mesh covered.
    pub coverage: f64,
    pub seconds_readback: f64,
    pub seconds_delaunay: f64,
    pub seconds_sdf_reset: f64,
    pub seconds_marching_tets: f64,
    /// The mesh rasterized in the step's view and read back.
    pub seconds_mesh_raster: f64,
    pub seconds_losses_smoothers: f64,
    /// The rasterizer's backward in wgpu and its readback.
    pub seconds_mesh_raster_backward: f64,
    /// The chain's backward on the CPU and the gradient uploads.
    pub seconds_backward: f64,
}

/// Gradients waiting for the parameter stage, per group name.
type Pending = Vec<(&'static str, Vec<f32>)>;

struct LoopState {
    used: Vec<usize>,
    /// The 3D filter's interval per used Gaussian, from the last tetrahedralization.
    intervals: Vec<f64>,
    tets: Vec<[u32; 4]>,
    /// Step of the last Delaunay (0: none yet) and the Gaussian count then.
    delaunay_step: u32,
    num_gaussians: usize,
    frame: MeshRasterFrame,
    pending: Option<Pending>,
    stats: MeshLoopStats,
}

/// The mesh phase (module docs).
pub struct MeshLoop {
    options: MeshLoopOptions,
    mcmc: McmcOptions,
    steps: u32,
    depth_scale: f64,
    /// Every view's name and camera, and which views are training views.
    cameras: Vec<(String, Pinhole)>,
    train: Vec<usize>,
    raster: MeshRasterKernels,
    add: AddAssign,
    renderer: RefCell<GpuRenderer>,
    state: RefCell<LoopState>,
}

impl MeshLoop {
    pub const NAME: &'static str = "mesh";

    /// The phase of a run of `steps` steps over `cameras` (every view), trained on `train`;
    /// `depth_scale` is L_MD's scale (the trainer's scene extent, MILo's `spatial_lr_scale`).
    pub fn new(
        ctx: &GpuContext,
        options: &MeshLoopOptions,
        mcmc: &McmcOptions,
        steps: u32,
        depth_scale: f64,
        cameras: Vec<(String, Pinhole)>,
        train: Vec<usize>,
    ) -> Result<Self, TrainingError> {
        let message = |e: &dyn std::fmt::Display| TrainingError::MeshPhase {
            step: 0,
            message: e.to_string(),
        };
        options.check().map_err(|e| message(&e))?;
        let raster = MeshRasterKernels::new(ctx).map_err(|e| message(&e))?;
        let frame = raster.frame(ctx);
        Ok(Self {
            options: options.clone(),
            mcmc: mcmc.clone(),
            steps,
            depth_scale,
            cameras,
            train,
            raster,
            add: AddAssign::new(ctx)?,
            renderer: RefCell::new(GpuRenderer::new(ctx)?),
            state: RefCell::new(LoopState {
                used: Vec::new(),
                intervals: Vec::new(),
                tets: Vec::new(),
                delaunay_step: 0,
                num_gaussians: 0,
                frame,
                pending: None,
                stats: MeshLoopStats::default(),
            }),
        })
    }

    fn start(&self) -> u32 {
        self.options.start_step(self.steps)
    }

    /// A new tetrahedralization at step `t`: none yet, the count changed, the phase's period,
    /// or an MCMC refinement since the last one (refinements run after their step).
    fn needs_delaunay(&self, state: &LoopState, t: u32, n: usize) -> bool {
        state.tets.is_empty()
            || state.num_gaussians != n
            || (t - self.start()) % self.options.delaunay_every == 0
            || (state.delaunay_step..t).any(|s| mcmc::should_refine(u64::from(s), &self.mcmc))
    }

    fn needs_sdf_reset(&self, t: u32) -> bool {
        let since = t - self.start();
        since == 0
            || (self.options.sdf_reset_every > 0
                && since % self.options.sdf_reset_every == 0
                && t < self.options.reset_stop_step(self.steps))
    }

    fn views(&self, cam_from_world: &[Isometry3<f64>]) -> Vec<SurfaceView> {
        self.train
            .iter()
            .map(|&v| SurfaceView {
                name: self.cameras[v].0.clone(),
                cam_from_world: cam_from_world[v],
                camera: self.cameras[v].1,
            })
            .collect()
    }

    /// The TSDF of `pivots` from every training view's median depth and opacity, rendered
    /// with the current Gaussians.
    fn fused_sdf(
        &self,
        inputs: &GpuInputs<'_>,
        views: &[SurfaceView],
        pivots: &PivotSet,
    ) -> Result<Vec<f64>, TrainingError> {
        let ctx = inputs.ctx;
        let mut renderer = self.renderer.borrow_mut();
        let mut maps = Vec::with_capacity(views.len());
        for view in views {
            renderer.forward(
                ctx,
                &inputs.params.scene,
                inputs.scene_sh_degree,
                &view.cam_from_world,
                &view.camera,
                inputs.render,
            )?;
            let pixels = (view.camera.width * view.camera.height) as u64;
            let images = renderer.images();
            let raw = ctx.submit_and_read::<f32>(
                ctx.encoder("mesh phase tsdf read"),
                &[(images.depth, 2 * pixels), (images.rgba, 4 * pixels)],
            )?;
            let depth: Vec<f64> = raw[0].chunks_exact(2).map(|c| f64::from(c[1])).collect();
            let alpha: Vec<f64> = raw[1].chunks_exact(4).map(|c| f64::from(c[3])).collect();
            maps.push((depth, alpha));
        }
        let tau = self.options.truncation * crate::surface::camera_radius(views);
        let (sdf, _) = crate::surface::fuse_views(
            &pivots.positions,
            views,
            &maps,
            tau,
            self.options.min_alpha,
        );
        Ok(sdf)
    }
}

/// Index of group `name` in the table.
fn group(inputs: &GpuInputs<'_>, name: &'static str) -> Result<usize, TrainingError> {
    inputs
        .params
        .groups
        .iter()
        .position(|g| g.name == name)
        .ok_or(TrainingError::MissingGroup(name))
}

fn lap(seconds: &mut f64, start: &mut Instant) {
    *seconds += start.elapsed().as_secs_f64();
    *start = Instant::now();
}

/// What a mesh step reads back: the geometry groups, opacities, SDF logits, splat depth.
struct StepRead {
    means: Vec<f32>,
    log_scales: Vec<f32>,
    quats: Vec<f32>,
    opacity_logits: Vec<f32>,
    sdf_logits: Vec<f32>,
    /// The splats' median depth of the step's view.
    splat_depth: Vec<f64>,
    /// Index of the SDF group in the table.
    sdf_group: usize,
}

impl StepRead {
    fn geometry(&self) -> Geometry<'_> {
        Geometry {
            means: &self.means,
            log_scales: &self.log_scales,
            quats: &self.quats,
        }
    }
}

/// The mesh losses of a step and the smoothers' value and vertex gradients.
struct StepLosses {
    image: chain::ImageLosses,
    smoothing: crate::mesh::smoothers::LossGrad,
}

impl MeshLoop {
    /// Step 1 (module docs): one sync.
    fn read(&self, inputs: &GpuInputs<'_>) -> Result<StepRead, TrainingError> {
        let (ctx, params) = (inputs.ctx, inputs.params);
        let pixels = (inputs.camera.width * inputs.camera.height) as u64;
        let ids = [MEANS, LOG_SCALES, QUATS, "opacity_logits", SDF_LOGITS]
            .map(|name| group(inputs, name));
        let ids: Vec<usize> = ids.into_iter().collect::<Result<_, _>>()?;
        let mut reads: Vec<(&wgpu::Buffer, u64)> = ids
            .iter()
            .map(|&g| (&params.values[g], params.len(g)))
            .collect();
        reads.push((inputs.rendered.depth, 2 * pixels));
        let mut raw = ctx
            .submit_and_read::<f32>(ctx.encoder("mesh phase read"), &reads)?
            .into_iter();
        let mut next = || raw.next().unwrap_or_default();
        let (means, log_scales, quats, opacity_logits, sdf_logits) =
            (next(), next(), next(), next(), next());
        let splat_depth = next().chunks_exact(2).map(|c| f64::from(c[1])).collect();
        Ok(StepRead {
            means,
            log_scales,
            quats,
            opacity_logits,
            sdf_logits,
            splat_depth,
            sdf_group: ids[4],
        })
    }

    /// Step 2: the tetrahedralization and SDF resets that are due; returns the step's pivots.
    fn prepare(
        &self,
        inputs: &GpuInputs<'_>,
        state: &mut LoopState,
        read: &mut StepRead,
        clock: &mut Instant,
    ) -> Result<PivotSet, TrainingError> {
        let t = inputs.step;
        let views = self.views(inputs.cam_from_world);
        let n = inputs.params.num_gaussians;
        if self.needs_delaunay(state, t, n) {
            state.used = chain::select_used(&read.opacity_logits, self.options.max_pivots / 9);
            let filter = self.options.filter_3d;
            state.intervals =
                chain::filter_intervals(&read.geometry(), &state.used, &views, filter);
            let pivots = chain::pivot_set(&read.geometry(), &state.used, &state.intervals);
            state.tets = self
                .options
                .delaunay
                .tetrahedralize(&pivots.positions)
                .map_err(|e| TrainingError::MeshPhase {
                    step: t,
                    message: format!("Delaunay of {} pivots: {e}", pivots.positions.len()),
                })?
                .tets;
            (state.delaunay_step, state.num_gaussians) = (t, n);
            state.stats.delaunays += 1;
            lap(&mut state.stats.seconds_delaunay, clock);
        }
        let pivots = chain::pivot_set(&read.geometry(), &state.used, &state.intervals);
        if self.needs_sdf_reset(t) {
            // Every Gaussian's pivots, not only the used ones: `glomesh mesh` may use more
            // Gaussians than the phase did, and they need an SDF too.
            let all: Vec<usize> = (0..n).collect();
            let filter = self.options.filter_3d;
            let intervals = chain::filter_intervals(&read.geometry(), &all, &views, filter);
            let offset = crate::mesh::pivots::subset_log_scale_offset(state.used.len(), n);
            let every_pivot =
                chain::pivot_set_with_offset(&read.geometry(), &all, &intervals, offset);
            let sdf = self.fused_sdf(inputs, &views, &every_pivot)?;
            for (logit, value) in read.sdf_logits.iter_mut().zip(sdf) {
                *logit = chain::logit_from_sdf(value) as f32;
            }
            // Lands before the step's submit: Adam steps the reset values.
            inputs.ctx.queue().write_buffer(
                &inputs.params.values[read.sdf_group],
                0,
                bytemuck::cast_slice(&read.sdf_logits),
            );
            state.stats.sdf_resets += 1;
            lap(&mut state.stats.seconds_sdf_reset, clock);
        }
        Ok(pivots)
    }

    /// Step 3 up to the losses: the mesh rasterized in the step's view (one sync), L_MD, L_MN
    /// and the smoothers.
    fn losses(
        &self,
        inputs: &GpuInputs<'_>,
        state: &mut LoopState,
        mesh: (&crate::mesh::TriMesh, &UploadedMesh),
        splat_depth: &[f64],
        clock: &mut Instant,
    ) -> Result<StepLosses, TrainingError> {
        let ctx = inputs.ctx;
        let fail = |e: &dyn std::fmt::Display| TrainingError::MeshPhase {
            step: inputs.step,
            message: e.to_string(),
        };
        let raster_options = MeshRasterOptions {
            near: inputs.render.near,
            ..Default::default()
        };
        let view = MeshView {
            camera: inputs.camera,
            cam_from_world: &inputs.cam_from_world[inputs.view],
            options: &raster_options,
        };
        let mut encoder = ctx.encoder("mesh phase raster");
        let (kernels, buffers) = (&self.raster, mesh.1.buffers());
        kernels
            .encode_forward(
                ctx,
                &mut encoder,
                &mut state.frame,
                buffers,
                view,
                Visibility::best_for(ctx),
            )
            .map_err(|e| fail(&e))?;
        let images = kernels
            .read_images(ctx, encoder, &state.frame)
            .map_err(|e| fail(&e))?;
        lap(&mut state.stats.seconds_mesh_raster, clock);
        let mesh_depth: Vec<f64> = images.depth.iter().map(|&d| f64::from(d)).collect();
        let mesh_normal: Vec<[f64; 3]> = images
            .normal
            .iter()
            .map(|n| [n[0], n[1], n[2]].map(f64::from))
            .collect();
        let loss_options = MeshLossOptions {
            depth_weight: self.options.depth_weight,
            normal_weight: self.options.normal_weight,
            depth_scale: self.depth_scale,
        };
        let image = chain::image_losses(
            &images.triangle,
            &mesh_depth,
            &mesh_normal,
            splat_depth,
            inputs.camera,
            &loss_options,
        )
        .map_err(|e| fail(&e))?;
        let smoothing = self
            .options
            .smoothing()
            .loss(&mesh.0.positions, &mesh.0.faces);
        lap(&mut state.stats.seconds_losses_smoothers, clock);
        Ok(StepLosses { image, smoothing })
    }

    /// The image stage (module docs, 1–4 up to the depth cotangent).
    fn image_stage(
        &self,
        inputs: &GpuInputs<'_>,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<(), TrainingError> {
        let (ctx, t) = (inputs.ctx, inputs.step);
        let fail = |e: &dyn std::fmt::Display| TrainingError::MeshPhase {
            step: t,
            message: e.to_string(),
        };
        let mut clock = Instant::now();
        let mut read = self.read(inputs)?;
        let mut state = self.state.borrow_mut();
        let state = &mut *state;
        lap(&mut state.stats.seconds_readback, &mut clock);
        let pivots = self.prepare(inputs, state, &mut read, &mut clock)?;
        let sdf = chain::used_sdf(&read.sdf_logits, &state.used);
        let surface = chain::extract(&pivots, &sdf, &state.tets, self.options.edge_filter)
            .map_err(|e| fail(&e))?;
        let stats = &mut state.stats;
        stats.mesh_steps += 1;
        (stats.pivots, stats.tets) = (pivots.positions.len(), state.tets.len());
        (stats.vertices, stats.faces) = (surface.mesh.positions.len(), surface.mesh.faces.len());
        lap(&mut stats.seconds_marching_tets, &mut clock);
        state.pending = None;
        if surface.mesh.faces.is_empty() {
            stats.empty_steps += 1;
            return Ok(());
        }
        let mesh = &surface.mesh;
        let uploaded =
            UploadedMesh::new(ctx, &mesh.positions, &mesh.faces).map_err(|e| fail(&e))?;
        let losses = self.losses(
            inputs,
            state,
            (mesh, &uploaded),
            &read.splat_depth,
            &mut clock,
        )?;
        let stats = &mut state.stats;
        (stats.depth_loss, stats.normal_loss) = (losses.image.depth, losses.image.normal);
        stats.smoothing_loss = losses.smoothing.value;
        stats.coverage = losses.image.covered as f64 / read.splat_depth.len().max(1) as f64;

        let d_raster = self.raster_backward(inputs, state, &uploaded, &losses.image)?;
        lap(&mut state.stats.seconds_mesh_raster_backward, &mut clock);
        let d_vertices: Vec<[f64; 3]> = d_raster
            .iter()
            .zip(&losses.smoothing.grad)
            .map(|(a, b)| [0, 1, 2].map(|c| a[c] + b[c]))
            .collect();
        let grads = chain::backward(
            &read.geometry(),
            &read.sdf_logits,
            &state.used,
            &pivots,
            &surface,
            &d_vertices,
        )
        .map_err(|e| fail(&e))?;
        let mut cotangent = vec![0.0f32; 2 * read.splat_depth.len()];
        for (p, g) in losses.image.grad_splat_depth.iter().enumerate() {
            cotangent[2 * p + 1] = *g as f32;
        }
        self.add
            .encode(ctx, encoder, inputs.cotangents.depth, &cotangent)?;
        let narrow = |v: Vec<f64>| v.into_iter().map(|g| g as f32).collect::<Vec<f32>>();
        state.pending = Some(vec![
            (MEANS, narrow(grads.means)),
            (LOG_SCALES, narrow(grads.log_scales)),
            (QUATS, narrow(grads.quats)),
            (SDF_LOGITS, narrow(grads.sdf_logits)),
        ]);
        lap(&mut state.stats.seconds_backward, &mut clock);
        Ok(())
    }

    /// The rasterizer's backward of the last forward: world-frame vertex gradients (one sync).
    fn raster_backward(
        &self,
        inputs: &GpuInputs<'_>,
        state: &LoopState,
        mesh: &UploadedMesh,
        losses: &chain::ImageLosses,
    ) -> Result<Vec<[f64; 3]>, TrainingError> {
        let ctx = inputs.ctx;
        let none = wgpu::BufferUsages::empty();
        let depth: Vec<f32> = losses.grad_mesh_depth.iter().map(|&g| g as f32).collect();
        let normal: Vec<f32> = losses
            .grad_mesh_normal
            .iter()
            .flat_map(|g| [g[0] as f32, g[1] as f32, g[2] as f32, 0.0])
            .collect();
        let depth = ctx.storage_buffer_from_slice("mesh phase depth cot", &depth, none);
        let normal = ctx.storage_buffer_from_slice("mesh phase normal cot", &normal, none);
        let grads = ctx.storage_buffer_zeroed(
            "mesh phase vertex grads",
            12 * mesh.num_vertices as u64,
            none,
        );
        let mut encoder = ctx.encoder("mesh phase raster backward");
        self.raster
            .encode_backward(
                ctx,
                &mut encoder,
                &state.frame,
                mesh.buffers(),
                MeshCotangents {
                    depth: &depth,
                    normal: &normal,
                },
                &grads,
                BackwardOptions::best_for(ctx),
            )
            .map_err(|e| TrainingError::MeshPhase {
                step: inputs.step,
                message: e.to_string(),
            })?;
        let raw = ctx.submit_and_read::<f32>(encoder, &[(&grads, 3 * mesh.num_vertices as u64)])?;
        Ok(raw[0]
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]].map(f64::from))
            .collect())
    }

    /// The parameter stage: the pending pivot and SDF gradients join the groups' gradients.
    fn parameter_stage(
        &self,
        inputs: &GpuInputs<'_>,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<(), TrainingError> {
        let pending = self.state.borrow_mut().pending.take();
        for (name, values) in pending.into_iter().flatten() {
            let g = group(inputs, name)?;
            self.add
                .encode(inputs.ctx, encoder, &inputs.params.grads[g], &values)?;
        }
        Ok(())
    }
}

impl Term for MeshLoop {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn stage(&self) -> TermStage {
        TermStage::Image
    }

    fn runs_in(&self, stage: TermStage) -> bool {
        matches!(stage, TermStage::Image | TermStage::Parameters)
    }

    fn schedule(&self) -> Schedule {
        Schedule {
            start: self.start(),
            stop: u32::MAX,
            every: self.options.every,
        }
    }

    fn writes_depth_normal(&self) -> bool {
        true
    }

    fn encode<'a>(
        &'a self,
        inputs: &GpuInputs<'a>,
        encoder: &mut wgpu::CommandEncoder,
        _reads: &mut Readbacks<'a>,
    ) -> Result<(), TrainingError> {
        match inputs.stage {
            TermStage::Image => self.image_stage(inputs, encoder),
            TermStage::Parameters => self.parameter_stage(inputs, encoder),
            TermStage::Host => Ok(()),
        }
    }

    fn report(&self) -> Option<serde_json::Value> {
        serde_json::to_value(&self.state.borrow().stats).ok()
    }
}
