//! The whole GPU renderer for one camera at a time: projection → tiles → rasterization, and the
//! backward through both, with every buffer owned here and reused across frames.
//!
//! Syncs per frame: the forward waits once (the tile binning reads back the number of
//! tile–Gaussian intersections to size the sort); the backward waits once, to read the 6-float
//! pose gradient together with whatever else the caller asks for in the same submit.

use nalgebra::Isometry3;

use super::error::SplatGpuError;
use super::layout::{
    proj_grad, ImagesGpu, ProjectedGpu, RenderUniforms, SceneArrays, SceneBuffers,
};
use super::project::{ProjectKernels, ProjectScratch, POSE_GRAD_LEN};
use super::raster::{AtomicsMode, BackwardSums, CotangentBuffers, RasterFrame, RasterKernels};
use crate::gpu::GpuContext;
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::gaussians::Gaussians;
use crate::splat::reference::{OutputGrads, RenderOutput, SceneGrads};

const PROJECTED_BYTES: u64 = std::mem::size_of::<ProjectedGpu>() as u64;

/// Pipelines and per-frame buffers of the GPU renderer.
pub struct GpuRenderer {
    project: ProjectKernels,
    raster: RasterKernels,
    atomics: AtomicsMode,
    frame: RasterFrame,
    scratch: ProjectScratch,
    /// Capacity in Gaussians of `projected`, `projected_grads` and `scratch`.
    capacity: usize,
    projected: wgpu::Buffer,
    projected_grads: wgpu::Buffer,
    pose_grad: wgpu::Buffer,
    uniforms_buffer: wgpu::Buffer,
    /// Uniforms of the last forward.
    uniforms: Option<RenderUniforms>,
}

impl GpuRenderer {
    /// Pipelines for `ctx`, float atomics and backward sums chosen by the adapter.
    pub fn new(ctx: &GpuContext) -> Result<Self, SplatGpuError> {
        Self::with_atomics(ctx, AtomicsMode::best_for(ctx))
    }

    /// As [`Self::new`] with an explicit accumulation mode (tests force the CAS fallback).
    pub fn with_atomics(ctx: &GpuContext, atomics: AtomicsMode) -> Result<Self, SplatGpuError> {
        Self::with_modes(ctx, atomics, BackwardSums::best_for(ctx))
    }

    /// As [`Self::new`] with explicit float atomics and backward sums (tests, benchmarks).
    pub fn with_modes(
        ctx: &GpuContext,
        atomics: AtomicsMode,
        sums: BackwardSums,
    ) -> Result<Self, SplatGpuError> {
        let project = ProjectKernels::new(ctx)?;
        let raster = RasterKernels::with_backward_sums(ctx, sums)?;
        let frame = raster.frame(ctx);
        let scratch = project.scratch(ctx, 1);
        let uniforms_buffer = ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("splat render uniforms"),
            size: std::mem::size_of::<RenderUniforms>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let none = wgpu::BufferUsages::empty();
        Ok(Self {
            project,
            raster,
            atomics,
            frame,
            scratch,
            capacity: 1,
            projected: ctx.storage_buffer_zeroed("splat projected", PROJECTED_BYTES, none),
            projected_grads: ctx.storage_buffer_zeroed("splat projected grads", 64, none),
            pose_grad: ctx.storage_buffer_zeroed("splat pose grad", 24, none),
            uniforms_buffer,
            uniforms: None,
        })
    }

    fn ensure_capacity(&mut self, ctx: &GpuContext, n: usize) {
        if n <= self.capacity {
            return;
        }
        // Grow by a quarter beyond the need so that MCMC growth does not reallocate every time.
        let capacity = n + n / 4;
        let none = wgpu::BufferUsages::empty();
        self.projected =
            ctx.storage_buffer_zeroed("splat projected", capacity as u64 * PROJECTED_BYTES, none);
        self.projected_grads = ctx.storage_buffer_zeroed(
            "splat projected grads",
            (capacity * proj_grad::STRIDE * 4) as u64,
            none,
        );
        self.scratch = self.project.scratch(ctx, capacity);
        self.capacity = capacity;
    }

    /// Renders `scene` from `cam_from_world`: projection and binning run and are waited for
    /// (one sync); the rasterizer is submitted, its images land in [`Self::images`].
    pub fn forward(
        &mut self,
        ctx: &GpuContext,
        scene: &SceneBuffers,
        scene_sh_degree: usize,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<(), SplatGpuError> {
        crate::splat::reference::check_camera(cam_from_world, camera)?;
        let n = scene.num_gaussians;
        self.ensure_capacity(ctx, n);
        let uniforms = RenderUniforms::new(cam_from_world, camera, options, n, scene_sh_degree);
        ctx.queue()
            .write_buffer(&self.uniforms_buffer, 0, bytemuck::bytes_of(&uniforms));
        let mut encoder = ctx.encoder("splat forward");
        self.project.encode_forward(
            ctx,
            &mut encoder,
            scene,
            &self.uniforms_buffer,
            &self.projected,
        )?;
        let encoder = self.raster.encode_forward(
            ctx,
            encoder,
            &mut self.frame,
            &self.projected,
            &self.uniforms_buffer,
            &uniforms,
        )?;
        ctx.queue().submit([encoder.finish()]);
        self.uniforms = Some(uniforms);
        Ok(())
    }

    /// The last forward's images: `rgba` (`array<vec4f>`), `depth` (`array<vec2f>`: expected,
    /// median), `normal` (`array<vec4f>`).
    pub fn images(&self) -> CotangentBuffers<'_> {
        CotangentBuffers {
            rgba: &self.frame.rgba,
            depth: &self.frame.depth,
            normal: &self.frame.normal,
        }
    }

    /// Reads the last forward's images back (one sync).
    pub fn read_images(&self, ctx: &GpuContext) -> Result<ImagesGpu, SplatGpuError> {
        self.frame.read_images(ctx)
    }

    /// Bytes of the GPU buffers this renderer holds now (projected records and their gradients,
    /// pose scratch, raster frame and tile buffers; not the scene, its gradients or the
    /// cotangents, which the caller owns, nor the per-frame uniform and readback buffers).
    pub fn allocated_bytes(&self) -> u64 {
        [
            &self.projected,
            &self.projected_grads,
            &self.pose_grad,
            &self.uniforms_buffer,
        ]
        .iter()
        .map(|b| b.size())
        .sum::<u64>()
            + self.scratch.allocated_bytes()
            + self.frame.allocated_bytes()
    }

    /// Tile–Gaussian intersections of the last forward.
    pub fn num_intersections(&self) -> u32 {
        self.frame.tiles.num_intersections()
    }

    /// The 6-float pose gradient `[ρ, φ]` buffer written by [`Self::encode_backward`].
    pub fn pose_grad_buffer(&self) -> &wgpu::Buffer {
        &self.pose_grad
    }

    /// Encodes the backward of the last forward for output cotangents `cotangents`: overwrites
    /// `scene_grads` and the pose gradient. Nothing runs until `encoder` is submitted.
    pub fn encode_backward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneBuffers,
        cotangents: CotangentBuffers<'_>,
        scene_grads: &SceneBuffers,
    ) -> Result<(), SplatGpuError> {
        if self.uniforms.is_none() {
            return Err(SplatGpuError::Shape {
                what: "renderer (backward before any forward)",
                got: 0,
                expected: 1,
            });
        }
        self.raster.encode_backward(
            ctx,
            encoder,
            &self.frame,
            &self.projected,
            &self.uniforms_buffer,
            cotangents,
            &self.projected_grads,
            self.atomics,
        )?;
        self.project.encode_backward(
            ctx,
            encoder,
            scene,
            &self.uniforms_buffer,
            &self.projected,
            &self.projected_grads,
            scene_grads,
            &self.pose_grad,
            &self.scratch,
        )
    }

    /// Uploads `gaussians`, renders and reads every output back: the reference's output type
    /// in f32 precision. Two syncs.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<RenderOutput, SplatGpuError> {
        check_scene(gaussians)?;
        let scene =
            SceneBuffers::upload(ctx, "splat scene", &SceneArrays::from_gaussians(gaussians));
        self.forward(
            ctx,
            &scene,
            gaussians.sh_degree,
            cam_from_world,
            camera,
            options,
        )?;
        Ok(self
            .read_images(ctx)?
            .to_render_output(camera.width, camera.height))
    }

    /// Uploads `gaussians` and the cotangents, runs forward and backward, reads the gradients
    /// back (two syncs): [`crate::splat::reference::render_backward`] on the GPU. `means2d`
    /// gradients are not read back (left zero).
    pub fn render_backward(
        &mut self,
        ctx: &GpuContext,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
        grads: &OutputGrads,
    ) -> Result<SceneGrads, SplatGpuError> {
        check_scene(gaussians)?;
        let pixels = camera.width * camera.height;
        for (what, got) in [
            ("rgb cotangents", grads.rgb.len()),
            ("alpha cotangents", grads.alpha.len()),
            ("expected-depth cotangents", grads.expected_depth.len()),
            ("median-depth cotangents", grads.median_depth.len()),
            ("normal cotangents", grads.normal.len()),
        ] {
            if got != pixels {
                return Err(SplatGpuError::Shape {
                    what,
                    got,
                    expected: pixels,
                });
            }
        }
        let n = gaussians.len();
        let scene =
            SceneBuffers::upload(ctx, "splat scene", &SceneArrays::from_gaussians(gaussians));
        let scene_grads = SceneBuffers::zeroed(ctx, "splat scene grads", n);
        self.forward(
            ctx,
            &scene,
            gaussians.sh_degree,
            cam_from_world,
            camera,
            options,
        )?;
        let cot = ImagesGpu::from_output_grads(grads);
        let none = wgpu::BufferUsages::empty();
        let rgba = ctx.storage_buffer_from_slice("cotangent rgba", &cot.rgba, none);
        let depth = ctx.storage_buffer_from_slice("cotangent depth", &cot.depth, none);
        let normal = ctx.storage_buffer_from_slice("cotangent normal", &cot.normal, none);
        let mut encoder = ctx.encoder("splat backward");
        self.encode_backward(
            ctx,
            &mut encoder,
            &scene,
            CotangentBuffers {
                rgba: &rgba,
                depth: &depth,
                normal: &normal,
            },
            &scene_grads,
        )?;
        let pose = ctx
            .submit_and_read::<f32>(encoder, &[(&self.pose_grad, POSE_GRAD_LEN as u64)])?
            .pop()
            .unwrap_or_default();
        let arrays = scene_grads.download(ctx)?;
        let as_scene = arrays.to_gaussians(gaussians.sh_degree);
        let mut out = SceneGrads::zeros(n);
        out.means = as_scene.means;
        out.log_scales = as_scene.log_scales;
        out.quats = as_scene.quats;
        out.opacity_logits = as_scene.opacity_logits;
        out.sh = as_scene.sh;
        for (k, v) in out.cam_from_world.iter_mut().enumerate() {
            *v = pose.get(k).copied().unwrap_or(f32::NAN) as f64;
        }
        Ok(out)
    }
}

fn check_scene(gaussians: &Gaussians) -> Result<(), SplatGpuError> {
    gaussians
        .check()
        .map_err(|e| SplatGpuError::Input(e.into()))
}

/// The GPU renderer as a [`crate::splat::render_views::FrameRenderer`] (uploads the scene per
/// frame: for `glomesh render`, not for training).
pub struct GpuFrames<'a> {
    pub ctx: &'a GpuContext,
    pub renderer: GpuRenderer,
}

impl crate::splat::render_views::FrameRenderer for GpuFrames<'_> {
    fn name(&self) -> String {
        format!("gpu ({})", self.ctx.adapter_info().name)
    }

    fn render_frame(
        &mut self,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<RenderOutput, Box<dyn std::error::Error + Send + Sync>> {
        Ok(self
            .renderer
            .render(self.ctx, gaussians, cam_from_world, camera, options)?)
    }
}
