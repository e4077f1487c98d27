//! Per-Gaussian projection on the GPU, forward and backward (WGSL in
//! `shaders/splat_project_common.wgsl`, `splat_project.wgsl`, `splat_project_backward.wgsl`).
//!
//! - Forward: one thread per Gaussian, [`SceneBuffers`] + [`RenderUniforms`] → one
//!   [`ProjectedGpu`] record each (culled = zeros), exactly the model of
//!   [`reference::project::project_gaussian`](crate::splat::reference::project::project_gaussian)
//!   and [`Projected::bounding_half_extents`](crate::splat::reference::project::Projected::bounding_half_extents).
//! - Backward: one thread per Gaussian, the rasterizer's [`layout::ProjectedGradsGpu`] →
//!   gradients of every scene parameter (a gradient [`SceneBuffers`], overwritten, zeros for
//!   culled Gaussians and for SH above the degree in use) as
//!   [`reference::project::project_backward`](crate::splat::reference::project::project_backward),
//!   and the pose gradient (the se(3) tangent `[ρ, φ]` of the left perturbation, as
//!   [`PoseGradAccum::to_tangent`](crate::splat::reference::project::PoseGradAccum::to_tangent))
//!   reduced on the GPU: a tree per 256-thread workgroup into [`ProjectScratch`], then one
//!   workgroup into 6 f32. Fixed summation order: the same input gives the same bits.
//!
//! f32 against the f64 reference: the 2D determinant comes from a closed-form sum of squares
//! (no `ac − b²` cancellation) and the 2D quantities are scaled by `1/tr Σ2D`, so thin and huge
//! Gaussians keep ~1e-6 relative accuracy; see the shader header. A Gaussian whose f32
//! intermediates overflow (log-scales above ~40, coordinates near 1e38) is culled on the GPU
//! where the f64 reference may still project it.
//!
//! Every `encode_*` only records work into the caller's encoder (no sync); the `project*`
//! conveniences upload, encode, submit and read back with one sync.

use nalgebra::Isometry3;
use wgpu::util::DeviceExt;

use super::error::SplatGpuError;
use super::layout::{proj_grad, ProjectedGpu, RenderUniforms, SceneArrays, SceneBuffers};
use crate::gpu::GpuContext;
use crate::splat::gaussians::Gaussians;
use crate::splat::reference::{Pinhole, RenderOptions};

const COMMON_WGSL: &str = include_str!("../../../shaders/splat_project_common.wgsl");
const FORWARD_WGSL: &str = include_str!("../../../shaders/splat_project.wgsl");
const BACKWARD_WGSL: &str = include_str!("../../../shaders/splat_project_backward.wgsl");

/// Threads per workgroup; must match `WG` in shaders/splat_project_common.wgsl.
pub const WORKGROUP_SIZE: u32 = 256;
/// f32 in the pose gradient: `[ρx, ρy, ρz, φx, φy, φz]`.
pub const POSE_GRAD_LEN: usize = 6;
/// Storage buffers the backward entry point binds (5 scene, projected, projected grads,
/// 5 scene grads, partial sums).
const BACKWARD_STORAGE_BUFFERS: u32 = 13;
const PROJECTED_BYTES: u64 = std::mem::size_of::<ProjectedGpu>() as u64;

/// The projection pipelines, created once per context.
pub struct ProjectKernels {
    forward: wgpu::ComputePipeline,
    backward: wgpu::ComputePipeline,
    reduce_pose: wgpu::ComputePipeline,
    max_workgroups_per_dimension: u32,
}

/// Per-workgroup pose partial sums of the backward pass, for scenes of up to `capacity`
/// Gaussians; reuse it across frames.
pub struct ProjectScratch {
    capacity: usize,
    partials: wgpu::Buffer,
}

impl ProjectScratch {
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Bytes of GPU buffers held.
    pub fn allocated_bytes(&self) -> u64 {
        self.partials.size()
    }
}

/// Workgroup grid covering `blocks`, folding into y beyond the per-dimension limit.
fn dispatch_grid(blocks: u32, max_per_dimension: u32) -> (u32, u32) {
    if blocks <= max_per_dimension {
        (blocks, 1)
    } else {
        let y = blocks.div_ceil(max_per_dimension);
        (blocks.div_ceil(y), y)
    }
}

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

fn scene_entries<'a>(
    scene: &'a SceneBuffers,
    uniforms: &'a wgpu::Buffer,
) -> Vec<wgpu::BindGroupEntry<'a>> {
    vec![
        entry(0, &scene.means),
        entry(1, &scene.log_scales),
        entry(2, &scene.quats),
        entry(3, &scene.opacity_logits),
        entry(4, &scene.sh),
        entry(5, uniforms),
    ]
}

fn check_size(
    which: &'static str,
    buffer: &wgpu::Buffer,
    needed: u64,
    count: usize,
) -> Result<(), SplatGpuError> {
    if buffer.size() < needed {
        return Err(SplatGpuError::BufferTooSmall {
            which,
            size: buffer.size(),
            needed,
            count,
        });
    }
    Ok(())
}

/// A uniform buffer (`UNIFORM | COPY_DST`) holding `uniforms`; rewrite it per frame with
/// `queue.write_buffer`.
pub fn uniform_buffer(ctx: &GpuContext, uniforms: &RenderUniforms) -> wgpu::Buffer {
    ctx.device()
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("splat render uniforms"),
            contents: bytemuck::bytes_of(uniforms),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        })
}

impl ProjectKernels {
    pub fn new(ctx: &GpuContext) -> Result<Self, SplatGpuError> {
        let available = ctx.limits().max_storage_buffers_per_shader_stage;
        if available < BACKWARD_STORAGE_BUFFERS {
            return Err(SplatGpuError::StorageBufferLimit {
                kernel: "splat projection backward",
                needed: BACKWARD_STORAGE_BUFFERS,
                available,
            });
        }
        let forward = ctx.compute_pipeline(
            "splat_project",
            &format!("{COMMON_WGSL}\n{FORWARD_WGSL}"),
            "project",
        )?;
        let backward_module = ctx.shader_module(
            "splat_project_backward",
            &format!("{COMMON_WGSL}\n{BACKWARD_WGSL}"),
        )?;
        let backward = ctx.compute_pipeline_from_module(
            "splat_project_backward",
            &backward_module,
            "project_backward",
        )?;
        let reduce_pose = ctx.compute_pipeline_from_module(
            "splat_project_backward",
            &backward_module,
            "reduce_pose",
        )?;
        Ok(Self {
            forward,
            backward,
            reduce_pose,
            max_workgroups_per_dimension: ctx.limits().max_compute_workgroups_per_dimension,
        })
    }

    /// The same kernels dispatched as if the device allowed at most `max` workgroups per grid
    /// dimension (at least 1): tests of the folded 2-D grid use it on small scenes.
    pub fn with_max_workgroups_per_dimension(mut self, max: u32) -> Self {
        self.max_workgroups_per_dimension = max.clamp(1, self.max_workgroups_per_dimension);
        self
    }

    /// Scratch for scenes of up to `capacity` Gaussians.
    pub fn scratch(&self, ctx: &GpuContext, capacity: usize) -> ProjectScratch {
        let blocks = capacity.div_ceil(WORKGROUP_SIZE as usize).max(1);
        ProjectScratch {
            capacity,
            partials: ctx.storage_buffer_zeroed(
                "splat_project pose partials",
                (blocks * POSE_GRAD_LEN * 4) as u64,
                wgpu::BufferUsages::empty(),
            ),
        }
    }

    fn grid(&self, num_gaussians: usize) -> Result<(u32, u32), SplatGpuError> {
        let max = u64::from(self.max_workgroups_per_dimension);
        let limit = (max * max * u64::from(WORKGROUP_SIZE)).min(u64::from(u32::MAX));
        if num_gaussians as u64 > limit {
            return Err(SplatGpuError::TooManyGaussians {
                count: num_gaussians,
                limit,
            });
        }
        let blocks = (num_gaussians as u32).div_ceil(WORKGROUP_SIZE);
        Ok(dispatch_grid(blocks, self.max_workgroups_per_dimension))
    }

    /// Records the forward pass: `projected` (≥ 80 bytes per Gaussian, `array<Projected>`)
    /// receives one record per Gaussian of `scene` (an empty scene records nothing). `uniforms` holds a [`RenderUniforms`] whose
    /// `num_gaussians` equals `scene.num_gaussians`.
    pub fn encode_forward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneBuffers,
        uniforms: &wgpu::Buffer,
        projected: &wgpu::Buffer,
    ) -> Result<(), SplatGpuError> {
        let n = scene.num_gaussians;
        let (x, y) = self.grid(n)?;
        if n == 0 {
            return Ok(());
        }
        check_size("projected", projected, n as u64 * PROJECTED_BYTES, n)?;
        let mut entries = scene_entries(scene, uniforms);
        entries.push(entry(6, projected));
        let bind_group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat_project"),
            layout: &self.forward.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("splat_project"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.forward);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
        Ok(())
    }

    /// Records the backward pass. Reads `scene`, `uniforms`, the forward's `projected` records
    /// and the rasterizer's `projected_grads` (`16 f32` per Gaussian, [`proj_grad`] offsets);
    /// overwrites `scene_grads` (same count as `scene`) and the 6 f32 of `pose_grad`
    /// (`[ρ, φ]`, storage usage, ≥ 24 bytes; an empty scene only clears it).
    #[allow(clippy::too_many_arguments)]
    pub fn encode_backward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneBuffers,
        uniforms: &wgpu::Buffer,
        projected: &wgpu::Buffer,
        projected_grads: &wgpu::Buffer,
        scene_grads: &SceneBuffers,
        pose_grad: &wgpu::Buffer,
        scratch: &ProjectScratch,
    ) -> Result<(), SplatGpuError> {
        let n = scene.num_gaussians;
        let (x, y) = self.grid(n)?;
        if scene_grads.num_gaussians != n {
            return Err(SplatGpuError::CountMismatch {
                which: "scene gradient buffers",
                got: scene_grads.num_gaussians,
                expected: n,
            });
        }
        if scratch.capacity < n {
            return Err(SplatGpuError::CountMismatch {
                which: "projection scratch (capacity)",
                got: scratch.capacity,
                expected: n,
            });
        }
        check_size("projected", projected, n as u64 * PROJECTED_BYTES, n)?;
        let grads_bytes = (n * proj_grad::STRIDE * 4) as u64;
        check_size("projected gradients", projected_grads, grads_bytes, n)?;
        check_size("pose gradient", pose_grad, (POSE_GRAD_LEN * 4) as u64, n)?;
        if n == 0 {
            encoder.clear_buffer(pose_grad, 0, Some((POSE_GRAD_LEN * 4) as u64));
            return Ok(());
        }

        let device = ctx.device();
        let mut entries = scene_entries(scene, uniforms);
        entries.extend([
            entry(6, projected),
            entry(7, projected_grads),
            entry(8, &scene_grads.means),
            entry(9, &scene_grads.log_scales),
            entry(10, &scene_grads.quats),
            entry(11, &scene_grads.opacity_logits),
            entry(12, &scene_grads.sh),
            entry(13, &scratch.partials),
        ]);
        let backward_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat_project_backward"),
            layout: &self.backward.get_bind_group_layout(0),
            entries: &entries,
        });
        let reduce_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat_project_backward reduce_pose"),
            layout: &self.reduce_pose.get_bind_group_layout(0),
            entries: &[
                entry(5, uniforms),
                entry(13, &scratch.partials),
                entry(14, pose_grad),
            ],
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("splat_project_backward"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.backward);
        pass.set_bind_group(0, &backward_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
        // wgpu orders dispatches of one pass by their storage dependencies (partials).
        pass.set_pipeline(&self.reduce_pose);
        pass.set_bind_group(0, &reduce_group, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        Ok(())
    }

    /// Uploads the scene and uniforms, runs the forward pass, reads the records back (one
    /// sync). The scene is checked as the reference renderer checks it.
    pub fn project(
        &self,
        ctx: &GpuContext,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<Vec<ProjectedGpu>, SplatGpuError> {
        let frame = Frame::upload(ctx, gaussians, cam_from_world, camera, options)?;
        let mut encoder = ctx.encoder("splat_project");
        self.encode_forward(
            ctx,
            &mut encoder,
            &frame.scene,
            &frame.uniforms,
            &frame.projected,
        )?;
        let n = gaussians.len() as u64;
        let mut reads = ctx.submit_and_read::<ProjectedGpu>(encoder, &[(&frame.projected, n)])?;
        Ok(reads.pop().unwrap_or_default())
    }

    /// Forward then backward in one submit, one sync: the scene-parameter gradients (in the
    /// [`SceneArrays`] layout) and the pose tangent `[ρ, φ]`, for the per-Gaussian cotangents
    /// `projected_grads` (`16·len()` f32, [`proj_grad`] offsets, indexed by Gaussian).
    pub fn project_backward(
        &self,
        ctx: &GpuContext,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
        projected_grads: &[f32],
    ) -> Result<(SceneArrays, [f32; POSE_GRAD_LEN]), SplatGpuError> {
        let n = gaussians.len();
        let expected = n * proj_grad::STRIDE;
        if projected_grads.len() != expected {
            return Err(SplatGpuError::ProjectedGradsLength {
                got: projected_grads.len(),
                expected,
                per: proj_grad::STRIDE,
            });
        }
        let frame = Frame::upload(ctx, gaussians, cam_from_world, camera, options)?;
        let grads_buffer = ctx.storage_buffer_from_slice(
            "splat projected grads",
            projected_grads,
            wgpu::BufferUsages::empty(),
        );
        let scene_grads = SceneBuffers::zeroed(ctx, "splat scene grads", n);
        let pose_grad = ctx.storage_buffer_zeroed(
            "splat pose grad",
            (POSE_GRAD_LEN * 4) as u64,
            wgpu::BufferUsages::empty(),
        );
        let scratch = self.scratch(ctx, n);
        let mut encoder = ctx.encoder("splat_project_backward");
        self.encode_forward(
            ctx,
            &mut encoder,
            &frame.scene,
            &frame.uniforms,
            &frame.projected,
        )?;
        self.encode_backward(
            ctx,
            &mut encoder,
            &frame.scene,
            &frame.uniforms,
            &frame.projected,
            &grads_buffer,
            &scene_grads,
            &pose_grad,
            &scratch,
        )?;
        use super::layout::{
            LOG_SCALE_STRIDE, MEAN_STRIDE, OPACITY_STRIDE, QUAT_STRIDE, SH_STRIDE,
        };
        let count = |stride: usize| (n * stride) as u64;
        let reads = ctx.submit_and_read::<f32>(
            encoder,
            &[
                (&scene_grads.means, count(MEAN_STRIDE)),
                (&scene_grads.log_scales, count(LOG_SCALE_STRIDE)),
                (&scene_grads.quats, count(QUAT_STRIDE)),
                (&scene_grads.opacity_logits, count(OPACITY_STRIDE)),
                (&scene_grads.sh, count(SH_STRIDE)),
                (&pose_grad, POSE_GRAD_LEN as u64),
            ],
        )?;
        let mut reads = reads.into_iter();
        let mut next = || reads.next().unwrap_or_default();
        let arrays = SceneArrays {
            means: next(),
            log_scales: next(),
            quats: next(),
            opacity_logits: next(),
            sh: next(),
        };
        let mut pose = [0.0; POSE_GRAD_LEN];
        let pose_read = next();
        for (out, value) in pose.iter_mut().zip(pose_read) {
            *out = value;
        }
        Ok((arrays, pose))
    }
}

/// One frame's inputs on the GPU, for the conveniences.
struct Frame {
    scene: SceneBuffers,
    uniforms: wgpu::Buffer,
    projected: wgpu::Buffer,
}

impl Frame {
    fn upload(
        ctx: &GpuContext,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<Self, SplatGpuError> {
        crate::splat::reference::check_inputs(gaussians, cam_from_world, camera)?;
        let n = gaussians.len();
        let scene =
            SceneBuffers::upload(ctx, "splat scene", &SceneArrays::from_gaussians(gaussians));
        let uniforms = RenderUniforms::new(cam_from_world, camera, options, n, gaussians.sh_degree);
        Ok(Self {
            scene,
            uniforms: uniform_buffer(ctx, &uniforms),
            // A binding holds at least one record, even for an empty scene.
            projected: ctx.storage_buffer_zeroed(
                "splat projected",
                n.max(1) as u64 * PROJECTED_BYTES,
                wgpu::BufferUsages::empty(),
            ),
        })
    }
}

/// [`ProjectKernels::project`] with kernels made for this call.
pub fn project_on_gpu(
    ctx: &GpuContext,
    gaussians: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
) -> Result<Vec<ProjectedGpu>, SplatGpuError> {
    ProjectKernels::new(ctx)?.project(ctx, gaussians, cam_from_world, camera, options)
}

/// [`ProjectKernels::project_backward`] with kernels made for this call.
pub fn project_backward_on_gpu(
    ctx: &GpuContext,
    gaussians: &Gaussians,
    cam_from_world: &Isometry3<f64>,
    camera: &Pinhole,
    options: &RenderOptions,
    projected_grads: &[f32],
) -> Result<(SceneArrays, [f32; POSE_GRAD_LEN]), SplatGpuError> {
    ProjectKernels::new(ctx)?.project_backward(
        ctx,
        gaussians,
        cam_from_world,
        camera,
        options,
        projected_grads,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_blocks_within_limit() {
        assert_eq!(dispatch_grid(0, 65535), (0, 1));
        assert_eq!(dispatch_grid(5, 2), (2, 3));
        for blocks in [1, 65535, 65536, 200_000, 4_000_000] {
            let (x, y) = dispatch_grid(blocks, 65535);
            assert!(x <= 65535 && y <= 65535);
            assert!(u64::from(x) * u64::from(y) >= u64::from(blocks));
        }
    }

    #[test]
    fn workgroup_size_matches_the_shader() {
        assert!(COMMON_WGSL.contains(&format!("const WG: u32 = {WORKGROUP_SIZE}u;")));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_STRIDE: u32 = {}u;", proj_grad::STRIDE)));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_DEPTH: u32 = {}u;", proj_grad::DEPTH)));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_COLOR: u32 = {}u;", proj_grad::COLOR)));
    }
}
