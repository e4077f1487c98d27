//! Per-Gaussian projection on the GPU, forward and backward (WGSL in
//! `shaders/splat_project_common.wgsl`, `splat_project.wgsl`, `splat_project_backward.wgsl`).
//!
//! - Forward: one thread per Gaussian, [`SceneBuffers`] + [`RenderUniforms`] → one
//!   [`ProjectedGpu`] record each (culled = zeros), exactly the model of
//!   [`reference::project::project_gaussian`](crate::splat::reference::project::project_gaussian)
//!   and [`Projected::bounding_half_extents`](crate::splat::reference::project::Projected::bounding_half_extents).
//! - Backward: one thread per Gaussian, the rasterizer's `ProjectedGradsGpu` ([`super::layout`]) →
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
//! SH in two bindings: the SH buffer (and its gradient) is 192 bytes per Gaussian, over one
//! storage binding's size limit from ~700k Gaussians on lavapipe (128 MiB). Both kernels bind it
//! as two ranges, Gaussians `[0, split)` and `[split, n)`, the split passed in a small uniform of
//! their own ([`ShSplitUniforms`]); `split = n` (the second binding unused) while the whole buffer
//! fits, so up to twice the limit binds ([`choose_sh_split`]).
//!
//! Every `encode_*` only records work into the caller's encoder (no sync); the `project*`
//! conveniences upload, encode, submit and read back with one sync.

use nalgebra::Isometry3;
use wgpu::util::DeviceExt;

use super::error::SplatGpuError;
use super::layout::{
    proj_grad, ProjectedGpu, RenderUniforms, SceneArrays, SceneBuffers, SH_STRIDE,
};
use crate::gpu::GpuContext;
use crate::gpu::{buffer_entry as entry, workgroup_grid as dispatch_grid};
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::gaussians::Gaussians;

const COMMON_WGSL: &str = include_str!("../../../shaders/splat_project_common.wgsl");
const FORWARD_WGSL: &str = include_str!("../../../shaders/splat_project.wgsl");
const BACKWARD_WGSL: &str = include_str!("../../../shaders/splat_project_backward.wgsl");

/// Threads per workgroup; must match `WG` in shaders/splat_project_common.wgsl.
pub const WORKGROUP_SIZE: u32 = 256;
/// f32 in the pose gradient: `[ρx, ρy, ρz, φx, φy, φz]`.
pub const POSE_GRAD_LEN: usize = 6;
/// Storage buffers the backward entry point binds (5 scene + the second SH half, projected,
/// projected grads, 5 scene grads + the second SH-gradient half, partial sums, and the render
/// and SH-split parameters, which are storage too: `crate::gpu` module docs).
const BACKWARD_STORAGE_BUFFERS: u32 = 17;
const PROJECTED_BYTES: u64 = std::mem::size_of::<ProjectedGpu>() as u64;
/// Bytes of SH (and SH gradient) per Gaussian.
const SH_BYTES: u64 = (SH_STRIDE * 4) as u64;

/// The projection kernels' own uniform block (WGSL `ShSplit` in
/// shaders/splat_project_common.wgsl): Gaussians below `sh_split` read their SH (and write
/// their SH gradient) in the first binding, the others in the second, re-indexed from 0.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShSplitUniforms {
    pub sh_split: u32,
    pub _pad: [u32; 3],
}

/// The Gaussian index at which the SH buffers of `n` Gaussians are cut into two storage
/// bindings: `n` when `n · 192` bytes fit one binding of `max_binding_bytes`, else the largest
/// multiple of the offset granularity (the smallest Gaussian count whose byte offset is a
/// multiple of `offset_alignment`) whose first half fits. `forced` (tests) asks for a cut there,
/// rounded down to the granularity and clamped to `n`. Errors with
/// [`SplatGpuError::TooLarge`] when either half exceeds the limit.
pub fn choose_sh_split(
    n: usize,
    forced: Option<usize>,
    offset_alignment: u32,
    max_binding_bytes: u64,
) -> Result<usize, SplatGpuError> {
    let granularity = sh_split_granularity(offset_alignment);
    let max_count = usize::try_from(max_binding_bytes / SH_BYTES).unwrap_or(usize::MAX);
    let split = match forced {
        Some(k) => k.min(n) / granularity * granularity,
        None if n <= max_count => n,
        None => (max_count / granularity * granularity).min(n),
    };
    if split > max_count || n - split > max_count {
        return Err(SplatGpuError::TooLarge {
            what:
                "scene SH buffer bytes (two storage bindings, each within the binding size limit)",
            got: n as u64 * SH_BYTES,
            limit: (max_count / granularity * granularity + max_count) as u64 * SH_BYTES,
        });
    }
    Ok(split)
}

/// Gaussians per step of a legal SH split: `split · 192` must be a multiple of the device's
/// `min_storage_buffer_offset_alignment` (a power of two).
pub fn sh_split_granularity(offset_alignment: u32) -> usize {
    let alignment = u64::from(offset_alignment.max(1));
    let mut a = alignment;
    let mut b = SH_BYTES;
    while b != 0 {
        (a, b) = (b, a % b);
    }
    (alignment / a) as usize
}

/// The two bindings of an SH buffer of `n` Gaussians cut at `split`; an empty half binds the
/// other half's range again (a binding cannot be empty; the shader never reads it).
fn sh_halves(
    buffer: &wgpu::Buffer,
    n: usize,
    split: usize,
) -> (wgpu::BindingResource<'_>, wgpu::BindingResource<'_>) {
    let range = |from: usize, to: usize| {
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer,
            offset: from as u64 * SH_BYTES,
            size: std::num::NonZeroU64::new((to - from) as u64 * SH_BYTES),
        })
    };
    let lo = if split > 0 { (0, split) } else { (split, n) };
    let hi = if split < n { (split, n) } else { (0, split) };
    (range(lo.0, lo.1), range(hi.0, hi.1))
}

/// The projection pipelines, created once per context.
pub struct ProjectKernels {
    forward: wgpu::ComputePipeline,
    backward: wgpu::ComputePipeline,
    reduce_pose: wgpu::ComputePipeline,
    max_workgroups_per_dimension: u32,
    offset_alignment: u32,
    max_binding_bytes: u64,
    forced_sh_split: Option<usize>,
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

fn scene_entries<'a>(
    scene: &'a SceneBuffers,
    uniforms: &'a wgpu::Buffer,
    split: usize,
    split_uniforms: &'a wgpu::Buffer,
) -> Vec<wgpu::BindGroupEntry<'a>> {
    let (sh_lo, sh_hi) = sh_halves(&scene.sh, scene.num_gaussians, split);
    vec![
        entry(0, &scene.means),
        entry(1, &scene.log_scales),
        entry(2, &scene.quats),
        entry(3, &scene.opacity_logits),
        wgpu::BindGroupEntry {
            binding: 4,
            resource: sh_lo,
        },
        entry(5, uniforms),
        wgpu::BindGroupEntry {
            binding: 15,
            resource: sh_hi,
        },
        entry(16, split_uniforms),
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

/// A read-only parameter buffer (`STORAGE | COPY_DST`; not `UNIFORM`: `crate::gpu` module
/// docs) holding `uniforms`; rewrite it per frame with `queue.write_buffer`.
pub fn uniform_buffer(ctx: &GpuContext, uniforms: &RenderUniforms) -> wgpu::Buffer {
    ctx.device()
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("splat render uniforms"),
            contents: bytemuck::bytes_of(uniforms),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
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
            offset_alignment: ctx.limits().min_storage_buffer_offset_alignment,
            max_binding_bytes: ctx.limits().max_storage_buffer_binding_size,
            forced_sh_split: None,
        })
    }

    /// The same kernels with the SH buffers cut into their two bindings at Gaussian `split`
    /// (rounded down to [`sh_split_granularity`], clamped to the scene) whatever their size:
    /// tests of the split use it on small scenes.
    pub fn with_sh_split_for_tests(mut self, split: usize) -> Self {
        self.forced_sh_split = Some(split);
        self
    }

    /// Where the SH buffers of `scene` are cut, checked against their size.
    fn sh_split(&self, scene: &SceneBuffers, which: &'static str) -> Result<usize, SplatGpuError> {
        let n = scene.num_gaussians;
        check_size(which, &scene.sh, n as u64 * SH_BYTES, n)?;
        choose_sh_split(
            n,
            self.forced_sh_split,
            self.offset_alignment,
            self.max_binding_bytes,
        )
    }

    fn split_uniforms(&self, ctx: &GpuContext, split: usize) -> wgpu::Buffer {
        let block = ShSplitUniforms {
            sh_split: split as u32,
            _pad: [0; 3],
        };
        ctx.device()
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("splat_project sh split"),
                contents: bytemuck::bytes_of(&block),
                usage: wgpu::BufferUsages::STORAGE,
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
        let split = self.sh_split(scene, "scene SH")?;
        let split_uniforms = self.split_uniforms(ctx, split);
        let mut entries = scene_entries(scene, uniforms, split, &split_uniforms);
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

        let split = self.sh_split(scene, "scene SH")?;
        check_size("scene SH gradient", &scene_grads.sh, n as u64 * SH_BYTES, n)?;
        let split_uniforms = self.split_uniforms(ctx, split);
        let (grad_sh_lo, grad_sh_hi) = sh_halves(&scene_grads.sh, n, split);
        let device = ctx.device();
        let mut entries = scene_entries(scene, uniforms, split, &split_uniforms);
        entries.extend([
            entry(6, projected),
            entry(7, projected_grads),
            entry(8, &scene_grads.means),
            entry(9, &scene_grads.log_scales),
            entry(10, &scene_grads.quats),
            entry(11, &scene_grads.opacity_logits),
            wgpu::BindGroupEntry {
                binding: 12,
                resource: grad_sh_lo,
            },
            entry(13, &scratch.partials),
            wgpu::BindGroupEntry {
                binding: 17,
                resource: grad_sh_hi,
            },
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
        use super::layout::{LOG_SCALE_STRIDE, MEAN_STRIDE, OPACITY_STRIDE, QUAT_STRIDE};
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
    fn sh_split_fits_both_halves_in_the_limit() {
        // 192 B per Gaussian, 256 B alignment: steps of 4 Gaussians.
        assert_eq!(sh_split_granularity(256), 4);
        assert_eq!(sh_split_granularity(64), 1);
        assert_eq!(sh_split_granularity(1), 1);
        let lavapipe = 128 << 20;
        // Fits one binding: no cut.
        assert_eq!(
            choose_sh_split(699_050, None, 256, lavapipe).unwrap(),
            699_050
        );
        assert_eq!(choose_sh_split(0, None, 256, lavapipe).unwrap(), 0);
        // 1M: the first binding as full as the granularity allows, the rest in the second.
        let split = choose_sh_split(1_000_000, None, 256, lavapipe).unwrap();
        assert_eq!(split, 699_048);
        assert_eq!(split as u64 * SH_BYTES % 256, 0);
        assert!(split as u64 * SH_BYTES <= lavapipe);
        assert!((1_000_000 - split) as u64 * SH_BYTES <= lavapipe);
        assert!(choose_sh_split(1_398_098, None, 256, lavapipe).is_ok());
        assert!(matches!(
            choose_sh_split(1_398_099, None, 256, lavapipe),
            Err(SplatGpuError::TooLarge { .. })
        ));
        // Forced cuts round down and clamp.
        assert_eq!(
            choose_sh_split(1100, Some(551), 256, lavapipe).unwrap(),
            548
        );
        assert_eq!(
            choose_sh_split(1100, Some(5000), 256, lavapipe).unwrap(),
            1100
        );
        assert_eq!(choose_sh_split(1100, Some(0), 256, lavapipe).unwrap(), 0);
        // A forced cut still has to fit.
        assert!(choose_sh_split(1100, Some(10), 256, 1000 * SH_BYTES).is_err());
    }

    #[test]
    fn workgroup_size_matches_the_shader() {
        assert!(COMMON_WGSL.contains(&format!("const WG: u32 = {WORKGROUP_SIZE}u;")));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_STRIDE: u32 = {}u;", proj_grad::STRIDE)));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_DEPTH: u32 = {}u;", proj_grad::DEPTH)));
        assert!(BACKWARD_WGSL.contains(&format!("const PG_COLOR: u32 = {}u;", proj_grad::COLOR)));
    }
}
