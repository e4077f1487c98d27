//! The tiled rasterizer, forward and backward (shaders/splat_rasterize*.wgsl), on top of the
//! binning of [`super::tiles`].
//!
//! # Syncs per frame
//! Forward: **one** (binning reads the intersection count back; see [`super::tiles`]).
//! Backward: none (it reuses the forward's tile lists and per-pixel state in [`RasterFrame`]).
//! Reading results back costs one more each; the test conveniences below do that.
//!
//! # Work per tile
//! One 8×1 workgroup per 16×16 tile, each invocation 32 pixels (16 rows of columns x and
//! x + 8), so one batch record read from workgroup memory serves 32 pixels and the backward sums
//! 32 pixels' terms in registers before its subgroup sum and atomics. The shape is lavapipe's:
//! it reads workgroup memory and reduces subgroups lane by lane, so the fewer invocations share
//! a record the better (shader comments; a hardware GPU would want more invocations per tile).
//! With each batch Gaussian the kernels compute the mask of the tile's 8-pixel half-rows its
//! ellipse reaches (`half_row_mask`, shaders/splat_common.wgsl, the tile test's slack); an
//! invocation, in the backward a whole subgroup, skips the Gaussians that reach none of its
//! pixels. On nerf-chair's 20k-point random init at 200×200 (lavapipe, 20-step training bench
//! under load ≈ 7) the backward went 54 s → 20 s from one pixel to 4 pixels per invocation,
//! forward and backward together 39 s → 28 s from the masks, and the backward 21 s → 16 s from
//! 4 to 8 pixels. With the per-pixel states in named variables (not a loop-indexed array) the
//! trained 67k-Gaussian scene went from 8 to 32 pixels per invocation: forward 1.2×, backward
//! 1.4× (README, renderer section).
//!
//! # Atomics
//! The backward adds its terms to the `ProjectedGradsGpu` buffer ([`super::layout`]: flat f32,
//! stride 16) with float atomics, skipping zero terms: [`AtomicsMode::Native`] uses `atomicAdd`
//! on `array<atomic<f32>>` (wgpu `SHADER_FLOAT32_ATOMIC`), [`AtomicsMode::CompareExchange`] a
//! compare-exchange loop on `atomic<u32>` with bitcasts (every adapter). [`BackwardSums`]
//! chooses whether a tile's pixel terms are first summed per Gaussian in workgroup memory.
//! Summation order varies from run to run, so gradients are reproducible to rounding only.
//!
//! Measured on lavapipe in one run (256×192, 5000 Gaussians, 23k tile intersections, dev
//! profile, a shared 2-core machine so ±20%): forward 0.11 s (binning up to the count readback
//! 5 ms); backward direct 0.45 s native / 1.11 s CAS, workgroup sums 0.90 s / 0.85 s.
//! Subgroup sums (lavapipe: 8 lanes), `cargo bench --bench splat_render -- --model M
//! --gpu-only --sums S` on nerf-chair's 20k-point random init (native atomics, load 4–5 on 2
//! cores): at 800×800 (1.07M intersections) forward + backward 45.6 s direct → 16.3 s subgroup;
//! at 200×200 (130k) 5.4 s → 4.2 s, of which the atomics are still about half (3.6 s → 2.3 s
//! with them replaced by a dead store).

use super::error::SplatGpuError;
use super::layout::{proj_grad, ImagesGpu, ProjectedGpu, RenderUniforms};
use super::tiles::{TileBuffers, TileKernels, COMMON_WGSL};
use crate::gpu::GpuContext;

const FORWARD_WGSL: &str = include_str!("../../../shaders/splat_rasterize.wgsl");
const BACKWARD_WGSL: &str = include_str!("../../../shaders/splat_rasterize_backward.wgsl");

mod sums;
use sums::{
    CAS_ADD_WGSL, DIRECT_SUMS_WGSL, GLOBAL_ADD_WGSL, NATIVE_ADD_WGSL, SUBGROUP_COMMON_WGSL,
    SUBGROUP_SUMS_WGSL, WORKGROUP_SUMS_WGSL,
};

/// How the backward accumulates f32 gradients.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AtomicsMode {
    /// `atomicAdd` on `atomic<f32>`; needs `ctx.features().f32_atomics`.
    Native,
    /// Compare-exchange loop on `atomic<u32>`; works everywhere.
    CompareExchange,
}

impl AtomicsMode {
    /// `Native` where the device has f32 atomics, else `CompareExchange`.
    pub fn best_for(ctx: &GpuContext) -> Self {
        if ctx.features().f32_atomics {
            Self::Native
        } else {
            Self::CompareExchange
        }
    }
}

/// Pipelines of binning and rasterization, created once per context.
pub struct RasterKernels {
    tiles: TileKernels,
    forward: wgpu::ComputePipeline,
    backward_cas: LazyPipeline,
    /// `None` without f32 atomics.
    backward_native: Option<LazyPipeline>,
}

/// A backward variant compiled on its first use: lavapipe takes seconds per variant of the
/// unrolled kernel without its shader cache, and a run uses one atomics mode (tests force the
/// other).
struct LazyPipeline {
    source: String,
    pipeline: std::sync::OnceLock<wgpu::ComputePipeline>,
}

impl LazyPipeline {
    fn new(source: String) -> Self {
        Self {
            source,
            pipeline: std::sync::OnceLock::new(),
        }
    }

    fn get(&self, ctx: &GpuContext) -> Result<&wgpu::ComputePipeline, SplatGpuError> {
        if let Some(pipeline) = self.pipeline.get() {
            return Ok(pipeline);
        }
        let pipeline = ctx.compute_pipeline(
            "splat_rasterize_backward",
            &self.source,
            "rasterize_backward",
        )?;
        Ok(self.pipeline.get_or_init(|| pipeline))
    }
}

/// One frame's buffers: tile lists, output images and the per-pixel state the backward reads.
/// Reused across frames while the sizes fit.
pub struct RasterFrame {
    pub tiles: TileBuffers,
    /// `array<vec4f>`: RGB and alpha.
    pub rgba: wgpu::Buffer,
    /// `array<vec2f>`: expected, median depth.
    pub depth: wgpu::Buffer,
    /// `array<vec4f>`: xyz.
    pub normal: wgpu::Buffer,
    /// `array<vec4u>`: final T bits, one past the last contributor, median index, expected depth
    /// bits.
    pub pixel_state: wgpu::Buffer,
    pixel_capacity: u32,
    width: u32,
    height: u32,
    /// Uniforms of the last forward (the backward checks against them).
    uniforms: Option<RenderUniforms>,
    /// One zero record, bound instead of a projected buffer too small to bind (no Gaussians).
    empty_projected: wgpu::Buffer,
}

/// Output cotangents on the GPU, in the image layouts of [`super::layout`].
#[derive(Clone, Copy)]
pub struct CotangentBuffers<'a> {
    pub rgba: &'a wgpu::Buffer,
    pub depth: &'a wgpu::Buffer,
    pub normal: &'a wgpu::Buffer,
}

fn entries<'a>(list: &[(u32, &'a wgpu::Buffer)]) -> Vec<wgpu::BindGroupEntry<'a>> {
    list.iter()
        .map(|&(binding, buffer)| crate::gpu::buffer_entry(binding, buffer))
        .collect()
}

impl RasterFrame {
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes of GPU buffers held: images, pixel state and the tile buffers.
    pub fn allocated_bytes(&self) -> u64 {
        [
            &self.rgba,
            &self.depth,
            &self.normal,
            &self.pixel_state,
            &self.empty_projected,
        ]
        .iter()
        .map(|b| b.size())
        .sum::<u64>()
            + self.tiles.allocated_bytes()
    }

    /// `projected`, or a one-record stand-in when it is too small for a binding (0 Gaussians).
    fn projected_binding<'a>(&'a self, projected: &'a wgpu::Buffer) -> &'a wgpu::Buffer {
        if projected.size() < std::mem::size_of::<ProjectedGpu>() as u64 {
            &self.empty_projected
        } else {
            projected
        }
    }

    fn alloc_images(ctx: &GpuContext, pixels: u32) -> [wgpu::Buffer; 4] {
        let px = u64::from(pixels.max(1));
        let make = |label, bytes| {
            ctx.storage_buffer_zeroed(label, px * bytes, wgpu::BufferUsages::empty())
        };
        [
            make("raster rgba", 16),
            make("raster depth", 8),
            make("raster normal", 16),
            make("raster pixel state", 16),
        ]
    }

    /// Reads the output images back (one sync).
    pub fn read_images(&self, ctx: &GpuContext) -> Result<ImagesGpu, SplatGpuError> {
        let n = u64::from(self.width * self.height);
        let encoder = ctx.encoder("raster images read");
        let mut reads = ctx.submit_and_read::<f32>(
            encoder,
            &[
                (&self.rgba, 4 * n),
                (&self.depth, 2 * n),
                (&self.normal, 4 * n),
            ],
        )?;
        let normal = reads.pop().unwrap_or_default();
        let depth = reads.pop().unwrap_or_default();
        let rgba = reads.pop().unwrap_or_default();
        Ok(ImagesGpu {
            rgba: rgba
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect(),
            depth: depth.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            normal: normal
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]])
                .collect(),
        })
    }
}

/// Where the backward sums a tile's pixel terms before the global atomics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackwardSums {
    /// One global atomic per (pixel, Gaussian, field) term. The default without subgroups
    /// ([`BackwardSums::best_for`]): on Mesa's software adapters the workgroup compare-exchange
    /// loops cost more than the global atomics they save (lavapipe native: 0.45 s → 0.90 s,
    /// module docs; llvmpipe GL: this crate's raster tests 2.8 s → 97 s).
    #[default]
    Direct,
    /// Per 128-Gaussian batch, summed per Gaussian in workgroup memory, then one global atomic
    /// per (tile, Gaussian, field). Lavapipe with CAS global atomics: 1.11 s → 0.85 s. Untried
    /// on hardware GPUs, where contended global atomics are the usual bottleneck.
    Workgroup,
    /// Summed per Gaussian over each subgroup's lanes (`subgroupAdd`), then one global atomic
    /// per (subgroup, Gaussian, nonzero field): a subgroup-size fold fewer atomics with no
    /// barrier. Needs `Features::SUBGROUP`.
    Subgroup,
}

impl BackwardSums {
    /// `Subgroup` where the adapter has subgroups, else `Direct`.
    ///
    /// (Summing the subgroup sums further over the tile's subgroups in workgroup memory — a
    /// slot per subgroup, flushed every 8 Gaussians behind two barriers — was tried: correct,
    /// but 1.2–1.9× slower on lavapipe, where most subgroups miss most of a tile's Gaussians and
    /// barriers switch between all 32 subgroups of the workgroup.)
    pub fn best_for(ctx: &GpuContext) -> Self {
        if Self::Subgroup.available(ctx) {
            Self::Subgroup
        } else {
            Self::Direct
        }
    }

    /// Whether `ctx`'s adapter has what this variant needs.
    pub fn available(self, ctx: &GpuContext) -> bool {
        let f = ctx.features();
        match self {
            Self::Direct | Self::Workgroup => true,
            Self::Subgroup => f.subgroups,
        }
    }
}

impl RasterKernels {
    /// Kernels with the adapter's best [`BackwardSums`].
    pub fn new(ctx: &GpuContext) -> Result<Self, SplatGpuError> {
        Self::with_backward_sums(ctx, BackwardSums::best_for(ctx))
    }

    pub fn with_backward_sums(ctx: &GpuContext, sums: BackwardSums) -> Result<Self, SplatGpuError> {
        let parts: &[&str] = match sums {
            BackwardSums::Direct => &[GLOBAL_ADD_WGSL, DIRECT_SUMS_WGSL],
            BackwardSums::Workgroup => &[WORKGROUP_SUMS_WGSL],
            BackwardSums::Subgroup if !sums.available(ctx) => {
                return Err(SplatGpuError::BackwardSumsUnavailable {
                    sums: format!("{sums:?}"),
                    adapter: ctx.adapter_info().name.clone(),
                })
            }
            BackwardSums::Subgroup => &[GLOBAL_ADD_WGSL, SUBGROUP_COMMON_WGSL, SUBGROUP_SUMS_WGSL],
        };
        let sums_wgsl = parts.join("\n");
        let forward = ctx.compute_pipeline(
            "splat_rasterize",
            &format!("{COMMON_WGSL}\n{FORWARD_WGSL}"),
            "rasterize",
        )?;
        let backward = |add: &str| {
            LazyPipeline::new(format!(
                "{COMMON_WGSL}\n{add}\n{sums_wgsl}\n{BACKWARD_WGSL}"
            ))
        };
        let backward_native = ctx
            .features()
            .f32_atomics
            .then(|| backward(NATIVE_ADD_WGSL));
        Ok(Self {
            tiles: TileKernels::new(ctx)?,
            forward,
            backward_cas: backward(CAS_ADD_WGSL),
            backward_native,
        })
    }

    /// Empty frame buffers; the first forward sizes them.
    pub fn frame(&self, ctx: &GpuContext) -> RasterFrame {
        let [rgba, depth, normal, pixel_state] = RasterFrame::alloc_images(ctx, 0);
        RasterFrame {
            tiles: self.tiles.buffers(ctx),
            rgba,
            depth,
            normal,
            pixel_state,
            pixel_capacity: 0,
            width: 0,
            height: 0,
            uniforms: None,
            empty_projected: ctx.storage_buffer_zeroed(
                "empty projected",
                std::mem::size_of::<ProjectedGpu>() as u64,
                wgpu::BufferUsages::empty(),
            ),
        }
    }

    /// Forward. Bins (appending to `encoder`, submitting it, **one sync**), then returns a new
    /// encoder with the tile writes, tile sort and rasterizer encoded but not submitted; the
    /// images land in `frame.rgba`/`depth`/`normal` once it runs. `projected` holds
    /// `uniforms.num_gaussians` [`ProjectedGpu`] records; `uniforms` is `uniforms_buffer`'s
    /// contents (the CPU needs the sizes).
    pub fn encode_forward(
        &self,
        ctx: &GpuContext,
        encoder: wgpu::CommandEncoder,
        frame: &mut RasterFrame,
        projected: &wgpu::Buffer,
        uniforms_buffer: &wgpu::Buffer,
        uniforms: &RenderUniforms,
    ) -> Result<wgpu::CommandEncoder, SplatGpuError> {
        let [width, height] = uniforms.image_size;
        let pixels = width.checked_mul(height).ok_or(SplatGpuError::TooLarge {
            what: "image pixels",
            got: u64::from(width) * u64::from(height),
            limit: u32::MAX.into(),
        })?;
        if pixels > frame.pixel_capacity {
            let [rgba, depth, normal, state] = RasterFrame::alloc_images(ctx, pixels);
            (frame.rgba, frame.depth, frame.normal, frame.pixel_state) =
                (rgba, depth, normal, state);
            frame.pixel_capacity = pixels;
        }
        frame.width = width;
        frame.height = height;
        frame.uniforms = Some(*uniforms);
        let mut encoder = self.tiles.bin(
            ctx,
            encoder,
            &mut frame.tiles,
            projected,
            uniforms_buffer,
            uniforms,
        )?;
        if pixels == 0 {
            return Ok(encoder);
        }
        let group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat_rasterize"),
            layout: &self.forward.get_bind_group_layout(0),
            entries: &entries(&[
                (0, frame.projected_binding(projected)),
                (1, uniforms_buffer),
                (2, frame.tiles.ranges()),
                (3, frame.tiles.tile_gaussians()),
                (4, &frame.rgba),
                (5, &frame.depth),
                (6, &frame.normal),
                (7, &frame.pixel_state),
            ]),
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("splat_rasterize"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.forward);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(uniforms.tile_count[0], uniforms.tile_count[1], 1);
        drop(pass);
        Ok(encoder)
    }

    /// Backward of the last forward run with `frame` (same `projected` and uniforms): zeroes
    /// `grads` (`ProjectedGradsGpu`, [`super::layout`]; `16·num_gaussians` f32)
    /// and accumulates into it. Only encodes (no sync).
    #[allow(clippy::too_many_arguments)]
    pub fn encode_backward(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        frame: &RasterFrame,
        projected: &wgpu::Buffer,
        uniforms_buffer: &wgpu::Buffer,
        cotangents: CotangentBuffers<'_>,
        grads: &wgpu::Buffer,
        atomics: AtomicsMode,
    ) -> Result<(), SplatGpuError> {
        let pipeline = match atomics {
            AtomicsMode::CompareExchange => &self.backward_cas,
            AtomicsMode::Native => self.backward_native.as_ref().ok_or_else(|| {
                SplatGpuError::F32AtomicsUnavailable {
                    adapter: ctx.adapter_info().name.clone(),
                }
            })?,
        }
        .get(ctx)?;
        let Some(uniforms) = frame.uniforms else {
            return Err(SplatGpuError::Shape {
                what: "frame (no forward encoded before the backward)",
                got: 0,
                expected: 1,
            });
        };
        let needed = u64::from(uniforms.num_gaussians) * (proj_grad::STRIDE as u64) * 4;
        if grads.size() < needed {
            return Err(SplatGpuError::TooLarge {
                what: "16·num_gaussians f32 (gradient buffer size)",
                got: needed,
                limit: grads.size(),
            });
        }
        let pixels = u64::from(frame.width * frame.height);
        for (what, buffer, bytes) in [
            ("rgba cotangent buffer bytes", cotangents.rgba, 16),
            ("depth cotangent buffer bytes", cotangents.depth, 8),
            ("normal cotangent buffer bytes", cotangents.normal, 16),
        ] {
            if buffer.size() < pixels * bytes {
                return Err(SplatGpuError::TooLarge {
                    what,
                    got: pixels * bytes,
                    limit: buffer.size(),
                });
            }
        }
        encoder.clear_buffer(grads, 0, None);
        if pixels == 0 {
            return Ok(());
        }
        let group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat_rasterize_backward"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries(&[
                (0, frame.projected_binding(projected)),
                (1, uniforms_buffer),
                (2, frame.tiles.ranges()),
                (3, frame.tiles.tile_gaussians()),
                (4, &frame.pixel_state),
                (5, cotangents.rgba),
                (6, cotangents.depth),
                (7, cotangents.normal),
                (8, grads),
            ]),
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("splat_rasterize_backward"),
            timestamp_writes: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(uniforms.tile_count[0], uniforms.tile_count[1], 1);
        Ok(())
    }

    fn upload(
        ctx: &GpuContext,
        projected: &[ProjectedGpu],
        uniforms: &RenderUniforms,
    ) -> Result<(wgpu::Buffer, wgpu::Buffer), SplatGpuError> {
        if projected.len() != uniforms.num_gaussians as usize {
            return Err(SplatGpuError::Shape {
                what: "projected records (uniforms.num_gaussians)",
                got: projected.len(),
                expected: uniforms.num_gaussians as usize,
            });
        }
        let projected =
            ctx.storage_buffer_from_slice("projected", projected, wgpu::BufferUsages::empty());
        let uniforms_buffer = ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("render uniforms"),
            size: std::mem::size_of::<RenderUniforms>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue()
            .write_buffer(&uniforms_buffer, 0, bytemuck::bytes_of(uniforms));
        Ok((projected, uniforms_buffer))
    }

    /// Upload, forward, read back: two syncs. Also returns the frame (tile lists, state).
    pub fn rasterize(
        &self,
        ctx: &GpuContext,
        projected: &[ProjectedGpu],
        uniforms: &RenderUniforms,
    ) -> Result<(ImagesGpu, RasterFrame), SplatGpuError> {
        let (projected_buffer, uniforms_buffer) = Self::upload(ctx, projected, uniforms)?;
        let mut frame = self.frame(ctx);
        let encoder = self.encode_forward(
            ctx,
            ctx.encoder("rasterize"),
            &mut frame,
            &projected_buffer,
            &uniforms_buffer,
            uniforms,
        )?;
        ctx.queue().submit([encoder.finish()]);
        let images = frame.read_images(ctx)?;
        Ok((images, frame))
    }

    /// Upload, forward, backward with `cotangents`, read the `ProjectedGradsGpu` flat f32 back
    /// (two syncs).
    pub fn rasterize_backward(
        &self,
        ctx: &GpuContext,
        projected: &[ProjectedGpu],
        uniforms: &RenderUniforms,
        cotangents: &ImagesGpu,
        atomics: AtomicsMode,
    ) -> Result<Vec<f32>, SplatGpuError> {
        let pixels = (uniforms.image_size[0] * uniforms.image_size[1]) as usize;
        for (what, got) in [
            ("rgba cotangents", cotangents.rgba.len()),
            ("depth cotangents", cotangents.depth.len()),
            ("normal cotangents", cotangents.normal.len()),
        ] {
            if got != pixels {
                return Err(SplatGpuError::Shape {
                    what,
                    got,
                    expected: pixels,
                });
            }
        }
        let (projected_buffer, uniforms_buffer) = Self::upload(ctx, projected, uniforms)?;
        let mut frame = self.frame(ctx);
        let mut encoder = self.encode_forward(
            ctx,
            ctx.encoder("rasterize backward"),
            &mut frame,
            &projected_buffer,
            &uniforms_buffer,
            uniforms,
        )?;
        let upload = |label, data: &[f32]| {
            ctx.storage_buffer_from_slice(label, data, wgpu::BufferUsages::empty())
        };
        let rgba = upload("cotangent rgba", cotangents.rgba.as_flattened());
        let depth = upload("cotangent depth", cotangents.depth.as_flattened());
        let normal = upload("cotangent normal", cotangents.normal.as_flattened());
        let len = projected.len() * proj_grad::STRIDE;
        let grads = ctx.storage_buffer_zeroed(
            "projected grads",
            len as u64 * 4,
            wgpu::BufferUsages::empty(),
        );
        self.encode_backward(
            ctx,
            &mut encoder,
            &frame,
            &projected_buffer,
            &uniforms_buffer,
            CotangentBuffers {
                rgba: &rgba,
                depth: &depth,
                normal: &normal,
            },
            &grads,
            atomics,
        )?;
        let mut reads = ctx.submit_and_read::<f32>(encoder, &[(&grads, len as u64)])?;
        Ok(reads.pop().unwrap_or_default())
    }
}

/// Test convenience: builds the kernels, rasterizes `projected` (indexed by Gaussian) and reads
/// the images back.
pub fn rasterize_on_gpu(
    ctx: &GpuContext,
    projected: &[ProjectedGpu],
    uniforms: &RenderUniforms,
) -> Result<ImagesGpu, SplatGpuError> {
    Ok(RasterKernels::new(ctx)?
        .rasterize(ctx, projected, uniforms)?
        .0)
}

/// Test convenience: forward then backward with `cotangents`; the `ProjectedGradsGpu` flat f32
/// (stride 16, offsets in [`proj_grad`]).
pub fn rasterize_backward_on_gpu(
    ctx: &GpuContext,
    projected: &[ProjectedGpu],
    uniforms: &RenderUniforms,
    cotangents: &ImagesGpu,
    atomics: AtomicsMode,
) -> Result<Vec<f32>, SplatGpuError> {
    RasterKernels::new(ctx)?.rasterize_backward(ctx, projected, uniforms, cotangents, atomics)
}
