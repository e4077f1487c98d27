//! The mesh rasterizer on the GPU (shaders/mesh_raster*.wgsl): forward and backward of
//! [`super::reference`] in f32, a software rasterizer in compute.
//!
//! # Forward: one thread per triangle, an atomic visibility buffer
//! 1. `transform_vertices`: world → camera frame, once per vertex.
//! 2. `rasterize`: each triangle walks its pixel box (the part beyond the near plane, clipped
//!    and projected) and offers every covered pixel the key `¬(depth_bits << 32 | face)` by
//!    atomic max into a per-pixel record cleared to 0: positive f32 depths order as their bits,
//!    so the record ends up holding the nearest hit, equal depths the smaller face — the
//!    reference's rule, with no sort and no readback (**zero syncs**). [`Visibility`] picks how:
//!    one `atomicMax` on `u64` where the adapter has `SHADER_INT64_ATOMIC_MIN_MAX` (lavapipe
//!    does), else two passes of 32-bit atomics, depth first, then the face among the hits whose
//!    depth bits equal the winner's. The second pass must recompute the depth bit for bit, so
//!    both passes are the **same entry point** (a phase flag read after the depth is computed):
//!    no second compilation of the arithmetic that could contract an FMA differently.
//! 3. `resolve`: per pixel, the record to the outputs — triangle id (`u32`, [`NO_TRIANGLE`]
//!    where none), depth (`f32`, the winning key's), unit camera-frame face normal (`vec4f`, as
//!    the splat renderer's normal image). They stay in [`MeshRasterFrame`]'s buffers for the
//!    losses.
//!
//! Why per-triangle rather than tiled (the splat renderer's binning): the mesh-in-the-loop meshes
//! are many small triangles (the bench's 100k-face sphere at 400×400 covers about 2 pixel
//! centres per visible face, the 500k one under 1), so a triangle's loop is short, and the
//! tiled path's sort and count readback would cost more than the work. Boxes are tight (pixel
//! centres within 0.05 px of the projected extent); padding them to whole pixels tested ~9
//! pixels per small face and cost the forward 273 → 172 ms at 500k faces (one loaded run
//! each). The weak spot is a big triangle: one thread loops over all its pixels (the 12-face
//! cube covering 2/3 of the view: 6–18 ms per forward over four loaded runs, as much as 10k
//! small faces); splitting large boxes over several threads is the fix if training views get
//! that close. About half of the forward at 500k faces is the `u64` atomics (lavapipe: 116 ms
//! with them skipped, 170–260 ms with); an `atomicLoad` pre-test would need
//! `SHADER_INT64_ATOMIC_ALL_OPS` and save only the occluded hits.
//!
//! # Backward: per-pixel atomics (default) or a per-triangle gather
//! Visibility is fixed (each pixel's forward id) and there is no antialiasing. Two variants
//! ([`BackwardMode`]), both adding rotated-to-world corner gradients with f32 atomics
//! ([`AtomicsMode`]: native `atomicAdd` with `SHADER_FLOAT32_ATOMIC`, else a compare-exchange
//! loop), so the order of the additions into a vertex varies between runs (rounding-level
//! differences):
//! - [`BackwardMode::PixelAtomics`] (`scatter_pixels`, the default): one thread per pixel, its
//!   face's 9 corner terms to the atomics. Work ∝ covered pixels.
//! - [`BackwardMode::TriangleGather`] (`gather`): one thread per triangle walks its pixel box
//!   again and sums, in registers and in a fixed order, the terms of the pixels whose id is its
//!   own (the normal's cotangents summed before its Jacobian: one normal per face), then 9
//!   atomics per visible face. Work ∝ the forward's (every face's box); atomics ∝ faces.
//!
//! Measured (`cargo run --example mesh_raster_bench`, 400×400, lavapipe on a loaded 2-core
//! machine): on the ~0.3 px² faces of the 500k-face sphere the per-pixel variant took 11–18 ms
//! against the gather's 97–217 ms (the gather walks all 500k boxes, hidden faces included); at
//! 10k faces they are even (7–15 ms); only for a few big faces (the 12-face cube, ~13k pixels
//! per face contending on 3 vertices) does the gather win, 3.8 ms against 10 ms. Meshes in the
//! loop are the small-face kind, hence the default.
//! The gradients are with respect to world-frame vertex positions, flat `f32`, 3 per vertex.

use bytemuck::{Pod, Zeroable};
use nalgebra::Isometry3;

use super::{check_camera, MeshRasterError, MeshRasterOptions, Pinhole};
use crate::gpu::{buffer_entry, workgroup_grid, GpuContext};
pub use crate::splat::gpu::raster::AtomicsMode;

const COMMON_WGSL: &str = include_str!("../../../../shaders/mesh_raster_common.wgsl");
const FORWARD_WGSL: &str = include_str!("../../../../shaders/mesh_raster.wgsl");
const RESOLVE_WGSL: &str = include_str!("../../../../shaders/mesh_raster_resolve.wgsl");
const BACKWARD_WGSL: &str = include_str!("../../../../shaders/mesh_raster_backward.wgsl");

mod snippets;
mod upload;

use snippets::{CAS_ADD_WGSL, NATIVE_ADD_WGSL, VISIBILITY_U32_WGSL, VISIBILITY_U64_WGSL};
pub use upload::{rasterize_backward_on_gpu, rasterize_on_gpu, UploadedMesh};

/// Threads per workgroup; must match `WG` in shaders/mesh_raster_common.wgsl.
const WORKGROUP_SIZE: u32 = 64;

/// How the forward resolves visibility.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// One `atomicMax` of a `u64` (depth, face) key; needs `ctx.features().u64_atomic_min_max`.
    U64Atomic,
    /// Two passes of `u32` atomics (depth, then face); every adapter.
    TwoPass32,
}

impl Visibility {
    /// `U64Atomic` where the adapter has it, else `TwoPass32`.
    pub fn best_for(ctx: &GpuContext) -> Self {
        if ctx.features().u64_atomic_min_max {
            Self::U64Atomic
        } else {
            Self::TwoPass32
        }
    }
}

/// How the backward turns per-pixel cotangents into vertex gradients (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackwardMode {
    /// One thread per triangle over its pixel box, sums in registers, 9 atomics per visible
    /// face.
    TriangleGather,
    /// One thread per pixel, 9 atomics per covered pixel.
    PixelAtomics,
}

/// The backward's variant: where the sums happen and which atomics add them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackwardOptions {
    pub mode: BackwardMode,
    pub atomics: AtomicsMode,
}

impl BackwardOptions {
    /// The measured default ([`BackwardMode`] choice in the module docs) with the adapter's best
    /// atomics.
    pub fn best_for(ctx: &GpuContext) -> Self {
        Self {
            mode: BackwardMode::PixelAtomics,
            atomics: AtomicsMode::best_for(ctx),
        }
    }
}

/// The kernels' parameter block; WGSL twin `MeshUniforms` in shaders/mesh_raster_common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MeshRasterUniforms {
    /// Columns of the `cam_from_world` rotation, each padded to 4 (WGSL `mat3x3f`).
    pub rotation: [[f32; 4]; 3],
    pub translation: [f32; 3],
    pub near: f32,
    pub focal: [f32; 2],
    pub principal: [f32; 2],
    pub image_size: [u32; 2],
    pub num_vertices: u32,
    pub num_faces: u32,
    /// `options.far`, clamped to `f32::MAX` (no infinities reach the shaders).
    pub far: f32,
    pub _pad: [u32; 3],
}

impl MeshRasterUniforms {
    pub fn new(
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &MeshRasterOptions,
        num_vertices: usize,
        num_faces: usize,
    ) -> Self {
        let r = cam_from_world.rotation.to_rotation_matrix().into_inner();
        let t = cam_from_world.translation.vector;
        let column = |c: usize| [r[(0, c)] as f32, r[(1, c)] as f32, r[(2, c)] as f32, 0.0];
        Self {
            rotation: [column(0), column(1), column(2)],
            translation: [t.x as f32, t.y as f32, t.z as f32],
            near: options.near as f32,
            focal: [camera.fx as f32, camera.fy as f32],
            principal: [camera.cx as f32, camera.cy as f32],
            image_size: [camera.width as u32, camera.height as u32],
            num_vertices: num_vertices as u32,
            num_faces: num_faces as u32,
            far: options.far.min(f32::MAX as f64) as f32,
            _pad: [0; 3],
        }
    }
}

/// A mesh on the GPU: world positions (flat `f32`, 3 per vertex) and faces (flat `u32`, 3 per
/// face), as marching tets will leave them.
#[derive(Clone, Copy)]
pub struct MeshBuffers<'a> {
    pub positions_world: &'a wgpu::Buffer,
    pub faces: &'a wgpu::Buffer,
    pub num_vertices: usize,
    pub num_faces: usize,
}

/// What a forward renders from: the camera, its pose and the clipping planes.
#[derive(Clone, Copy, Debug)]
pub struct MeshView<'a> {
    pub camera: &'a Pinhole,
    pub cam_from_world: &'a Isometry3<f64>,
    pub options: &'a MeshRasterOptions,
}

/// Per-pixel output cotangents on the GPU: depth `array<f32>`, normal `array<vec4f>` (xyz).
#[derive(Clone, Copy)]
pub struct MeshCotangents<'a> {
    pub depth: &'a wgpu::Buffer,
    pub normal: &'a wgpu::Buffer,
}

/// One frame's buffers, reused while the sizes fit.
pub struct MeshRasterFrame {
    uniforms_buffer: wgpu::Buffer,
    uniforms: Option<MeshRasterUniforms>,
    verts_cam: wgpu::Buffer,
    visibility: wgpu::Buffer,
    /// `array<u32>`: visible face per pixel, [`NO_TRIANGLE`] where none.
    pub triangle: wgpu::Buffer,
    /// `array<f32>`: view depth, 0 where none.
    pub depth: wgpu::Buffer,
    /// `array<vec4f>`: unit camera-frame face normal (w = 0), 0 where none.
    pub normal: wgpu::Buffer,
    vertex_capacity: usize,
    pixel_capacity: usize,
}

/// The forward outputs read back to the CPU.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshImagesGpu {
    pub width: usize,
    pub height: usize,
    pub triangle: Vec<u32>,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 4]>,
}

/// The pipelines, created once per context.
pub struct MeshRasterKernels {
    transform: wgpu::ComputePipeline,
    raster_u64: Option<wgpu::ComputePipeline>,
    raster_u32: wgpu::ComputePipeline,
    resolve: wgpu::ComputePipeline,
    /// `[gather, scatter_pixels]` with native f32 atomics; `None` without them.
    backward_native: Option<[wgpu::ComputePipeline; 2]>,
    /// The same with compare-exchange atomics.
    backward_cas: [wgpu::ComputePipeline; 2],
    /// The two-pass path's phase flags, 0 and 1.
    phases: [wgpu::Buffer; 2],
}

fn bind_group(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    label: &str,
    list: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<_> = list
        .iter()
        .map(|&(b, buffer)| buffer_entry(b, buffer))
        .collect();
    ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

fn dispatch(
    ctx: &GpuContext,
    encoder: &mut wgpu::CommandEncoder,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    threads: usize,
) {
    if threads == 0 {
        return;
    }
    let workgroups = (threads as u32).div_ceil(WORKGROUP_SIZE);
    let (x, y) = workgroup_grid(
        workgroups,
        ctx.limits().max_compute_workgroups_per_dimension,
    );
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: None,
        timestamp_writes: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.dispatch_workgroups(x, y, 1);
}

impl MeshRasterKernels {
    pub fn new(ctx: &GpuContext) -> Result<Self, MeshRasterError> {
        let forward = |snippet: &str| format!("{COMMON_WGSL}\n{snippet}\n{FORWARD_WGSL}");
        let module_u32 = ctx.shader_module("mesh_raster u32", &forward(VISIBILITY_U32_WGSL))?;
        let raster_u64 = if ctx.features().u64_atomic_min_max {
            let module = ctx.shader_module("mesh_raster u64", &forward(VISIBILITY_U64_WGSL))?;
            Some(ctx.compute_pipeline_from_module("mesh_raster u64", &module, "rasterize")?)
        } else {
            None
        };
        let backward = |add: &str| -> Result<[wgpu::ComputePipeline; 2], MeshRasterError> {
            let label = "mesh_raster_backward";
            let module =
                ctx.shader_module(label, &format!("{COMMON_WGSL}\n{add}\n{BACKWARD_WGSL}"))?;
            Ok([
                ctx.compute_pipeline_from_module(label, &module, "gather")?,
                ctx.compute_pipeline_from_module(label, &module, "scatter_pixels")?,
            ])
        };
        let backward_native = if ctx.features().f32_atomics {
            Some(backward(NATIVE_ADD_WGSL)?)
        } else {
            None
        };
        let phase = |value: u32| {
            ctx.storage_buffer_from_slice(
                "mesh_raster phase",
                &[value],
                wgpu::BufferUsages::empty(),
            )
        };
        Ok(Self {
            transform: ctx.compute_pipeline_from_module(
                "mesh_raster transform",
                &module_u32,
                "transform_vertices",
            )?,
            raster_u64,
            raster_u32: ctx.compute_pipeline_from_module(
                "mesh_raster u32",
                &module_u32,
                "rasterize",
            )?,
            resolve: ctx.compute_pipeline(
                "mesh_raster_resolve",
                &format!("{COMMON_WGSL}\n{RESOLVE_WGSL}"),
                "resolve",
            )?,
            backward_native,
            backward_cas: backward(CAS_ADD_WGSL)?,
            phases: [phase(0), phase(1)],
        })
    }

    /// Empty frame buffers; the first forward sizes them.
    pub fn frame(&self, ctx: &GpuContext) -> MeshRasterFrame {
        let zeroed =
            |label, bytes| ctx.storage_buffer_zeroed(label, bytes, wgpu::BufferUsages::empty());
        MeshRasterFrame {
            uniforms_buffer: zeroed(
                "mesh_raster uniforms",
                std::mem::size_of::<MeshRasterUniforms>() as u64,
            ),
            uniforms: None,
            verts_cam: zeroed("mesh_raster verts_cam", 16),
            visibility: zeroed("mesh_raster visibility", 8),
            triangle: zeroed("mesh_raster triangle", 4),
            depth: zeroed("mesh_raster depth", 4),
            normal: zeroed("mesh_raster normal", 16),
            vertex_capacity: 0,
            pixel_capacity: 0,
        }
    }

    fn size_frame(ctx: &GpuContext, frame: &mut MeshRasterFrame, vertices: usize, pixels: usize) {
        let zeroed = |label, bytes: usize| {
            ctx.storage_buffer_zeroed(label, bytes as u64, wgpu::BufferUsages::empty())
        };
        if vertices > frame.vertex_capacity {
            frame.verts_cam = zeroed("mesh_raster verts_cam", 16 * vertices);
            frame.vertex_capacity = vertices;
        }
        if pixels > frame.pixel_capacity {
            frame.visibility = zeroed("mesh_raster visibility", 8 * pixels);
            frame.triangle = zeroed("mesh_raster triangle", 4 * pixels);
            frame.depth = zeroed("mesh_raster depth", 4 * pixels);
            frame.normal = zeroed("mesh_raster normal", 16 * pixels);
            frame.pixel_capacity = pixels;
        }
    }

    /// Encodes the forward into `encoder` (no sync); the outputs land in `frame.triangle`,
    /// `frame.depth`, `frame.normal` once it runs. The uniforms are written with
    /// `queue.write_buffer`, so encode one forward per frame per submission.
    pub fn encode_forward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        frame: &mut MeshRasterFrame,
        mesh: MeshBuffers<'_>,
        view: MeshView<'_>,
        visibility: Visibility,
    ) -> Result<(), MeshRasterError> {
        let MeshView {
            camera,
            cam_from_world,
            options,
        } = view;
        check_camera(camera, options)?;
        check_mesh_buffers(&mesh)?;
        let pixels = camera.width as u64 * camera.height as u64;
        if pixels > u64::from(u32::MAX / 4) {
            return Err(MeshRasterError::TooLarge {
                what: "image pixels",
                got: pixels,
                limit: u64::from(u32::MAX / 4),
            });
        }
        Self::size_frame(ctx, frame, mesh.num_vertices, pixels as usize);
        let uniforms = MeshRasterUniforms::new(
            cam_from_world,
            camera,
            options,
            mesh.num_vertices,
            mesh.num_faces,
        );
        ctx.queue()
            .write_buffer(&frame.uniforms_buffer, 0, bytemuck::bytes_of(&uniforms));
        frame.uniforms = Some(uniforms);

        let transform = bind_group(
            ctx,
            &self.transform,
            "mesh_raster transform",
            &[
                (0, &frame.uniforms_buffer),
                (2, &frame.verts_cam),
                (3, mesh.positions_world),
            ],
        );
        dispatch(ctx, encoder, &self.transform, &transform, mesh.num_vertices);
        self.encode_visibility(ctx, encoder, frame, mesh, visibility)?;
        let resolve = bind_group(
            ctx,
            &self.resolve,
            "mesh_raster resolve",
            &[
                (0, &frame.uniforms_buffer),
                (1, mesh.faces),
                (2, &frame.verts_cam),
                (4, &frame.visibility),
                (5, &frame.triangle),
                (6, &frame.depth),
                (7, &frame.normal),
            ],
        );
        dispatch(ctx, encoder, &self.resolve, &resolve, pixels as usize);
        Ok(())
    }

    /// The visibility clear and rasterize pass(es).
    fn encode_visibility(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        frame: &MeshRasterFrame,
        mesh: MeshBuffers<'_>,
        visibility: Visibility,
    ) -> Result<(), MeshRasterError> {
        let (raster, phases) = match visibility {
            Visibility::TwoPass32 => (
                &self.raster_u32,
                vec![Some(&self.phases[0]), Some(&self.phases[1])],
            ),
            Visibility::U64Atomic => {
                let raster =
                    self.raster_u64
                        .as_ref()
                        .ok_or_else(|| MeshRasterError::Unavailable {
                            what: "u64 visibility",
                            feature: "SHADER_INT64_ATOMIC_MIN_MAX",
                            adapter: ctx.adapter_info().name.clone(),
                        })?;
                (raster, vec![None])
            }
        };
        encoder.clear_buffer(&frame.visibility, 0, None);
        for phase in phases {
            let mut list = vec![
                (0, &frame.uniforms_buffer),
                (1, mesh.faces),
                (2, &frame.verts_cam),
                (4, &frame.visibility),
            ];
            list.extend(phase.map(|buffer| (10, buffer)));
            let group = bind_group(ctx, raster, "mesh_raster rasterize", &list);
            dispatch(ctx, encoder, raster, &group, mesh.num_faces);
        }
        Ok(())
    }

    /// Encodes the backward of the last forward encoded with `frame` (same mesh buffers): zeroes
    /// `grad_positions` (flat `f32`, 3 per vertex, world frame) and accumulates into it. No sync.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_backward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        frame: &MeshRasterFrame,
        mesh: MeshBuffers<'_>,
        cotangents: MeshCotangents<'_>,
        grad_positions: &wgpu::Buffer,
        variant: BackwardOptions,
    ) -> Result<(), MeshRasterError> {
        let uniforms = frame.uniforms.ok_or(MeshRasterError::NoForward)?;
        check_mesh_buffers(&mesh)?;
        if uniforms.num_vertices as usize != mesh.num_vertices
            || uniforms.num_faces as usize != mesh.num_faces
        {
            return Err(MeshRasterError::Shape {
                what: "mesh faces (the forward's)",
                got: mesh.num_faces,
                expected: uniforms.num_faces as usize,
            });
        }
        let pixels = u64::from(uniforms.image_size[0]) * u64::from(uniforms.image_size[1]);
        for (what, buffer, needed) in [
            ("depth cotangent bytes", cotangents.depth, 4 * pixels),
            ("normal cotangent bytes", cotangents.normal, 16 * pixels),
            (
                "vertex gradient bytes",
                grad_positions,
                12 * mesh.num_vertices as u64,
            ),
        ] {
            if buffer.size() < needed {
                return Err(MeshRasterError::TooLarge {
                    what,
                    got: needed,
                    limit: buffer.size(),
                });
            }
        }
        let pipelines = match variant.atomics {
            AtomicsMode::CompareExchange => &self.backward_cas,
            AtomicsMode::Native => {
                self.backward_native
                    .as_ref()
                    .ok_or_else(|| MeshRasterError::Unavailable {
                        what: "native f32 atomics",
                        feature: "SHADER_FLOAT32_ATOMIC",
                        adapter: ctx.adapter_info().name.clone(),
                    })?
            }
        };
        let (pipeline, threads) = match variant.mode {
            BackwardMode::TriangleGather => (&pipelines[0], mesh.num_faces),
            BackwardMode::PixelAtomics => (&pipelines[1], pixels as usize),
        };
        encoder.clear_buffer(grad_positions, 0, None);
        let group = bind_group(
            ctx,
            pipeline,
            "mesh_raster backward",
            &[
                (0, &frame.uniforms_buffer),
                (1, mesh.faces),
                (2, &frame.verts_cam),
                (5, &frame.triangle),
                (8, cotangents.depth),
                (9, cotangents.normal),
                (11, grad_positions),
            ],
        );
        dispatch(ctx, encoder, pipeline, &group, threads);
        Ok(())
    }

    /// Reads the forward outputs of `frame` back after `encoder` runs: one sync.
    pub fn read_images(
        &self,
        ctx: &GpuContext,
        encoder: wgpu::CommandEncoder,
        frame: &MeshRasterFrame,
    ) -> Result<MeshImagesGpu, MeshRasterError> {
        Ok(Self::read_with(ctx, encoder, frame, &[])?.0)
    }

    /// The forward outputs and the first `count` u32 of each `extra` buffer, one sync.
    fn read_with(
        ctx: &GpuContext,
        encoder: wgpu::CommandEncoder,
        frame: &MeshRasterFrame,
        extra: &[(&wgpu::Buffer, u64)],
    ) -> Result<(MeshImagesGpu, Vec<Vec<u32>>), MeshRasterError> {
        let uniforms = frame.uniforms.ok_or(MeshRasterError::NoForward)?;
        let [width, height] = uniforms.image_size.map(|v| v as usize);
        let n = (width * height) as u64;
        let mut list = vec![
            (&frame.triangle, n),
            (&frame.depth, n),
            (&frame.normal, 4 * n),
        ];
        list.extend_from_slice(extra);
        let mut reads = ctx.submit_and_read::<u32>(encoder, &list)?.into_iter();
        let mut next = || reads.next().unwrap_or_default();
        let (triangle, depth, normal) = (next(), next(), next());
        let images = MeshImagesGpu {
            width,
            height,
            triangle,
            depth: depth.into_iter().map(f32::from_bits).collect(),
            normal: normal
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]].map(f32::from_bits))
                .collect(),
        };
        Ok((images, reads.collect()))
    }
}

fn check_mesh_buffers(mesh: &MeshBuffers<'_>) -> Result<(), MeshRasterError> {
    for (what, buffer, needed) in [
        (
            "position buffer bytes",
            mesh.positions_world,
            12 * mesh.num_vertices as u64,
        ),
        ("face buffer bytes", mesh.faces, 12 * mesh.num_faces as u64),
    ] {
        if buffer.size() < needed {
            return Err(MeshRasterError::TooLarge {
                what,
                got: needed,
                limit: buffer.size(),
            });
        }
    }
    for (what, count) in [("vertices", mesh.num_vertices), ("faces", mesh.num_faces)] {
        if count as u64 > u64::from(u32::MAX / 4) {
            return Err(MeshRasterError::TooLarge {
                what,
                got: count as u64,
                limit: u64::from(u32::MAX / 4),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniforms_match_the_wgsl_layout() {
        assert_eq!(std::mem::size_of::<MeshRasterUniforms>(), 112);
        assert!(COMMON_WGSL.contains(&format!("const WG: u32 = {WORKGROUP_SIZE}u;")));
        assert!(COMMON_WGSL.contains("far: f32, _pad0: u32, _pad1: u32, _pad2: u32,"));
    }
}
