//! The photometric loss on the GPU: value and gradient of `(1 − λ)·L1 + λ·(1 − SSIM)` for one
//! image pair, in the renderer's layout (`array<vec4f>` RGBA, row-major, pixel `j·width + i`;
//! alpha ignored, its gradient written 0).
//!
//! Four separable window passes (shaders/photometric_loss.wgsl; the formulas are those of
//! [`super::loss`]) and, only when the value is wanted, a deterministic tree reduction
//! (shaders/sum_reduce.wgsl: fixed addition order, no float atomics) of the per-pixel loss into
//! a 4-byte buffer. Everything is encoded into the caller's encoder: a training step costs no
//! CPU↔GPU sync unless it reads the value.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::loss::{gaussian_window, LossOptions, SSIM_WINDOW};
use super::{check_buffer, grid_1d, TrainError};
use crate::gpu::buffer_entry as entry;
use crate::gpu::GpuContext;

const LOSS_WGSL: &str = include_str!("../../shaders/photometric_loss.wgsl");
const REDUCE_WGSL: &str = include_str!("../../shaders/sum_reduce.wgsl");

/// Side of the image passes' square workgroup; matches `@workgroup_size(16, 16)`.
const TILE: u32 = 16;
/// Values one reduction workgroup sums (256 threads × 2).
const REDUCE_BLOCK: u32 = 512;
/// Bytes per RGBA pixel.
const PIXEL_BYTES: u64 = 16;
/// The largest number of storage buffers one pass binds (forward_v: 8 images and its
/// parameters, which are storage too: `crate::gpu` module docs).
const STORAGE_BINDINGS: u32 = 9;

/// WGSL `Params` of photometric_loss.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct LossParams {
    width: u32,
    height: u32,
    lambda: f32,
    c1: f32,
    c2: f32,
    inv_count: f32,
    _pad: [u32; 2],
    weights: [f32; 12],
}

/// WGSL `Params` of sum_reduce.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct ReduceParams {
    len: u32,
    scale: f32,
    _pad: [u32; 2],
}

struct ReduceLevel {
    bind_group: wgpu::BindGroup,
    groups: u32,
}

/// Pipelines and scratch for one image size; reusable for every image pair of that size.
pub struct PhotometricLoss {
    device: wgpu::Device,
    width: u32,
    height: u32,
    options: LossOptions,
    max_workgroups: u32,
    forward_h: wgpu::ComputePipeline,
    forward_v: wgpu::ComputePipeline,
    backward_h: wgpu::ComputePipeline,
    backward_v: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    /// s0..s3, then pa, pb, pc.
    scratch: Vec<wgpu::Buffer>,
    per_pixel: wgpu::Buffer,
    /// Intermediate reduction levels (the last level writes `value`).
    _level_sums: Vec<wgpu::Buffer>,
    value: wgpu::Buffer,
    forward_v_group: wgpu::BindGroup,
    backward_h_group: wgpu::BindGroup,
    reduce_levels: Vec<ReduceLevel>,
}

impl PhotometricLoss {
    /// Pipelines and scratch for `width × height` images with the default options (λ = 0.2).
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Self, TrainError> {
        Self::with_options(ctx, width, height, &LossOptions::default())
    }

    /// Pipelines and scratch for `width × height` images and any [`LossOptions`].
    pub fn with_options(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        options: &LossOptions,
    ) -> Result<Self, TrainError> {
        options.validate()?;
        let pixels = check_image_size(ctx.limits(), width, height)?;
        let module = ctx.shader_module("photometric_loss", LOSS_WGSL)?;
        let pipeline = |name| ctx.compute_pipeline_from_module("photometric_loss", &module, name);
        let forward_h = pipeline("forward_h")?;
        let forward_v = pipeline("forward_v")?;
        let backward_h = pipeline("backward_h")?;
        let backward_v = pipeline("backward_v")?;
        let reduce = ctx.compute_pipeline("sum_reduce", REDUCE_WGSL, "sum_blocks")?;

        let loss_params = loss_params(options, width, height, pixels);
        let device = ctx.device().clone();
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("photometric_loss params"),
            contents: bytemuck::bytes_of(&loss_params),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let (scratch, per_pixel, value) = image_buffers(ctx, pixels);
        let (forward_v_group, backward_h_group) = fixed_bind_groups(
            &device,
            &forward_v,
            &backward_h,
            &params,
            &scratch,
            &per_pixel,
        );
        let (level_sums, reduce_levels) = reduce_chain(
            ctx,
            &reduce,
            &per_pixel,
            &value,
            pixels,
            loss_params.inv_count,
        );
        Ok(Self {
            device,
            width,
            height,
            options: *options,
            max_workgroups: ctx.limits().max_compute_workgroups_per_dimension,
            forward_h,
            forward_v,
            backward_h,
            backward_v,
            reduce,
            params,
            scratch,
            per_pixel,
            _level_sums: level_sums,
            value,
            forward_v_group,
            backward_h_group,
            reduce_levels,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn options(&self) -> &LossOptions {
        &self.options
    }

    /// The 4-byte storage buffer (`f32`) that holds the loss after an [`Self::encode`] with
    /// `want_value`; callers may copy it elsewhere without a sync.
    pub fn value_buffer(&self) -> &wgpu::Buffer {
        &self.value
    }

    /// Each image buffer must hold `width·height` pixels, and the gradient must not be an input.
    fn check_images(
        &self,
        rendered: &wgpu::Buffer,
        target: &wgpu::Buffer,
        grad_out: &wgpu::Buffer,
    ) -> Result<(), TrainError> {
        let needed = u64::from(self.width) * u64::from(self.height) * PIXEL_BYTES;
        check_buffer("rendered", rendered, needed)?;
        check_buffer("target", target, needed)?;
        check_buffer("gradient", grad_out, needed)?;
        if grad_out == rendered || grad_out == target {
            // wgpu would reject the read-only and read-write bindings of one buffer (a panic).
            return Err(TrainError::AliasedBuffers {
                written: "gradient",
                read: if grad_out == rendered {
                    "rendered"
                } else {
                    "target"
                },
            });
        }
        Ok(())
    }

    /// Encode the loss of `rendered` against `target` (both `array<vec4f>`, `width·height`
    /// pixels): writes `∂L/∂rendered` to `grad_out` (alpha 0) and, if `want_value`, the loss to
    /// [`Self::value_buffer`]. Only encodes; nothing runs until the caller submits `encoder`.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        rendered: &wgpu::Buffer,
        target: &wgpu::Buffer,
        grad_out: &wgpu::Buffer,
        want_value: bool,
    ) -> Result<(), TrainError> {
        self.check_images(rendered, target, grad_out)?;
        let forward_h_group = bind_group(
            &self.device,
            "photometric_loss forward_h",
            &self.forward_h,
            &[
                entry(0, &self.params),
                entry(1, rendered),
                entry(2, target),
                entry(3, &self.scratch[0]),
                entry(4, &self.scratch[1]),
                entry(5, &self.scratch[2]),
                entry(6, &self.scratch[3]),
            ],
        );
        let backward_v_group = bind_group(
            &self.device,
            "photometric_loss backward_v",
            &self.backward_v,
            &[
                entry(0, &self.params),
                entry(1, rendered),
                entry(2, target),
                entry(3, &self.scratch[0]),
                entry(4, &self.scratch[1]),
                entry(5, &self.scratch[2]),
                entry(11, grad_out),
            ],
        );
        let (gx, gy) = (self.width.div_ceil(TILE), self.height.div_ceil(TILE));
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("photometric_loss"),
            timestamp_writes: None,
        });
        // wgpu orders the dispatches of one pass by their storage dependencies.
        for (pipeline, group) in [
            (&self.forward_h, &forward_h_group),
            (&self.forward_v, &self.forward_v_group),
            (&self.backward_h, &self.backward_h_group),
            (&self.backward_v, &backward_v_group),
        ] {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
        }
        if want_value {
            pass.set_pipeline(&self.reduce);
            for level in &self.reduce_levels {
                let (x, y) = grid_1d(level.groups, self.max_workgroups);
                pass.set_bind_group(0, &level.bind_group, &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        Ok(())
    }

    /// Read the loss written by the last submitted [`Self::encode`] with `want_value` (one sync).
    pub fn read_value(&self, ctx: &GpuContext) -> Result<f32, TrainError> {
        let values = ctx.read_buffer::<f32>(&self.value, 1)?;
        Ok(values.first().copied().unwrap_or(f32::NAN))
    }

    /// The per-pixel loss contributions `(1 − λ)·Σc|x − y| + λ·Σc(1 − ssim)` of the last encode
    /// (before the 1/(3N) mean); a storage buffer of `width·height` f32.
    pub fn per_pixel_buffer(&self) -> &wgpu::Buffer {
        &self.per_pixel
    }
}

/// The pixel count of a `width × height` image, if the device can bind and dispatch it.
fn check_image_size(limits: &wgpu::Limits, width: u32, height: u32) -> Result<u64, TrainError> {
    let pixels = u64::from(width) * u64::from(height);
    if pixels == 0 {
        return Err(TrainError::EmptyImage {
            width: width as usize,
            height: height as usize,
        });
    }
    let needed = pixels * PIXEL_BYTES;
    if needed > limits.max_storage_buffer_binding_size {
        return Err(TrainError::TooLarge {
            what: "an RGBA image (bytes in one storage binding)",
            needed,
            limit: limits.max_storage_buffer_binding_size,
        });
    }
    let max_side = u64::from(limits.max_compute_workgroups_per_dimension) * u64::from(TILE);
    if u64::from(width.max(height)) > max_side {
        return Err(TrainError::TooLarge {
            what: "an image side (pixels; one workgroup row per 16)",
            needed: u64::from(width.max(height)),
            limit: max_side,
        });
    }
    if limits.max_storage_buffers_per_shader_stage < STORAGE_BINDINGS {
        return Err(TrainError::TooFewStorageBindings {
            needed: STORAGE_BINDINGS,
            limit: limits.max_storage_buffers_per_shader_stage,
        });
    }
    Ok(pixels)
}

/// The shader's constants: options in f32 and the SSIM window's weights.
fn loss_params(options: &LossOptions, width: u32, height: u32, pixels: u64) -> LossParams {
    let window = gaussian_window(options.sigma);
    let mut weights = [0.0f32; 12];
    for k in 0..SSIM_WINDOW {
        weights[k] = window[k] as f32;
    }
    LossParams {
        width,
        height,
        lambda: options.lambda as f32,
        c1: options.c1 as f32,
        c2: options.c2 as f32,
        inv_count: (1.0 / (3.0 * pixels as f64)) as f32,
        _pad: [0; 2],
        weights,
    }
}

/// The image-sized scratch: the 7 RGBA window buffers (s0..s3, pa, pb, pc), the per-pixel loss
/// and the 4-byte value.
fn image_buffers(ctx: &GpuContext, pixels: u64) -> (Vec<wgpu::Buffer>, wgpu::Buffer, wgpu::Buffer) {
    let scratch: Vec<wgpu::Buffer> = ["s0", "s1", "s2", "s3", "pa", "pb", "pc"]
        .iter()
        .map(|name| {
            ctx.storage_buffer_zeroed(
                &format!("photometric_loss {name}"),
                pixels * PIXEL_BYTES,
                wgpu::BufferUsages::empty(),
            )
        })
        .collect();
    let per_pixel = ctx.storage_buffer_zeroed(
        "photometric_loss per pixel",
        pixels * 4,
        wgpu::BufferUsages::empty(),
    );
    let value = ctx.storage_buffer_zeroed("photometric_loss value", 4, wgpu::BufferUsages::empty());
    (scratch, per_pixel, value)
}

fn bind_group(
    device: &wgpu::Device,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    entries: &[wgpu::BindGroupEntry],
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries,
    })
}

/// The bind groups of the two passes that bind only the loss's own buffers: built once, where
/// the other two bind the caller's images and are built per [`PhotometricLoss::encode`].
fn fixed_bind_groups(
    device: &wgpu::Device,
    forward_v: &wgpu::ComputePipeline,
    backward_h: &wgpu::ComputePipeline,
    params: &wgpu::Buffer,
    scratch: &[wgpu::Buffer],
    per_pixel: &wgpu::Buffer,
) -> (wgpu::BindGroup, wgpu::BindGroup) {
    let forward_v_group = bind_group(
        device,
        "photometric_loss forward_v",
        forward_v,
        &[
            entry(0, params),
            entry(3, &scratch[0]),
            entry(4, &scratch[1]),
            entry(5, &scratch[2]),
            entry(6, &scratch[3]),
            entry(7, &scratch[4]),
            entry(8, &scratch[5]),
            entry(9, &scratch[6]),
            entry(10, per_pixel),
        ],
    );
    let backward_h_group = bind_group(
        device,
        "photometric_loss backward_h",
        backward_h,
        &[
            entry(0, params),
            entry(3, &scratch[0]),
            entry(4, &scratch[1]),
            entry(5, &scratch[2]),
            entry(7, &scratch[4]),
            entry(8, &scratch[5]),
            entry(9, &scratch[6]),
        ],
    );
    (forward_v_group, backward_h_group)
}

/// The reduction levels `per_pixel → partial sums → … → value` over `pixels` values (the last
/// scaled by `inv_count`), and the partial-sum buffers they bind.
fn reduce_chain(
    ctx: &GpuContext,
    reduce: &wgpu::ComputePipeline,
    per_pixel: &wgpu::Buffer,
    value: &wgpu::Buffer,
    pixels: u64,
    inv_count: f32,
) -> (Vec<wgpu::Buffer>, Vec<ReduceLevel>) {
    let mut lens = vec![pixels as u32];
    while *lens.last().unwrap_or(&1) > 1 {
        let last = lens[lens.len() - 1];
        lens.push(last.div_ceil(REDUCE_BLOCK));
    }
    // A 1-pixel image still gets one level (per_pixel → value, scaled).
    let levels = (lens.len() - 1).max(1);
    let level_sums: Vec<wgpu::Buffer> = lens[1..]
        .iter()
        .take(levels - 1)
        .map(|&len| {
            ctx.storage_buffer_zeroed(
                "photometric_loss partial sums",
                u64::from(len) * 4,
                wgpu::BufferUsages::empty(),
            )
        })
        .collect();
    let reduce_levels = (0..levels)
        .map(|k| {
            let input = if k == 0 {
                per_pixel
            } else {
                &level_sums[k - 1]
            };
            let last = k + 1 >= levels;
            let output = if last { value } else { &level_sums[k] };
            let scale = if last { inv_count } else { 1.0 };
            reduce_level(ctx.device(), reduce, input, output, lens[k], scale)
        })
        .collect();
    (level_sums, reduce_levels)
}

/// One pass of the sum: blocks of `len` values of `input` to `output`, times `scale`.
fn reduce_level(
    device: &wgpu::Device,
    reduce: &wgpu::ComputePipeline,
    input: &wgpu::Buffer,
    output: &wgpu::Buffer,
    len: u32,
    scale: f32,
) -> ReduceLevel {
    let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("sum_reduce params"),
        contents: bytemuck::bytes_of(&ReduceParams {
            len,
            scale,
            _pad: [0; 2],
        }),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let entries = [entry(0, &uniform), entry(1, input), entry(2, output)];
    ReduceLevel {
        bind_group: bind_group(device, "sum_reduce", reduce, &entries),
        groups: len.div_ceil(REDUCE_BLOCK),
    }
}

/// Upload both images, compute the loss and its gradient, read both back (one sync): for tests
/// and one-off evaluations. Returns `(loss, ∂L/∂rendered as RGBA with alpha 0)`.
pub fn photometric_loss_on_gpu(
    ctx: &GpuContext,
    rendered: &[[f32; 4]],
    target: &[[f32; 4]],
    width: u32,
    height: u32,
    options: &LossOptions,
) -> Result<(f32, Vec<[f32; 4]>), TrainError> {
    let pixels = width as usize * height as usize;
    for (which, image) in [("rendered", rendered), ("target", target)] {
        if image.len() != pixels {
            return Err(TrainError::ImageSize {
                which,
                len: image.len(),
                width: width as usize,
                height: height as usize,
            });
        }
    }
    let loss = PhotometricLoss::with_options(ctx, width, height, options)?;
    let rendered_buf =
        ctx.storage_buffer_from_slice("rendered", rendered, wgpu::BufferUsages::empty());
    let target_buf = ctx.storage_buffer_from_slice("target", target, wgpu::BufferUsages::empty());
    let grad = ctx.storage_buffer_zeroed(
        "photometric_loss gradient",
        pixels as u64 * PIXEL_BYTES,
        wgpu::BufferUsages::empty(),
    );
    let mut encoder = ctx.encoder("photometric_loss");
    loss.encode(&mut encoder, &rendered_buf, &target_buf, &grad, true)?;
    let reads = ctx.submit_and_read::<f32>(
        encoder,
        &[(&grad, 4 * pixels as u64), (loss.value_buffer(), 1)],
    )?;
    let value = reads[1].first().copied().unwrap_or(f32::NAN);
    let grad_rgba = reads[0]
        .chunks_exact(4)
        .map(|px| [px[0], px[1], px[2], px[3]])
        .collect();
    Ok((value, grad_rgba))
}
