//! Adam, as torch implements it (3DGS and gsplat both use `torch.optim.Adam`), on the CPU (the
//! f64 reference) and on the GPU (shaders/adam.wgsl), and the per-group learning rates of 3DGS.
//!
//! One step at (1-based) step `t` with learning rate `lr`:
//! `m ← β1·m + (1−β1)·g`, `v ← β2·v + (1−β2)·g²`,
//! `p ← p − lr/(1−β1^t) · m / (√v/√(1−β2^t) + ε)` (torch's `_single_tensor_adam`; ε is added
//! after the bias correction of √v).
//!
//! The GPU kernel does not skip non-finite gradients; it counts them and records the earliest
//! step and, at that step, the smallest index that had one ([`AdamState::read_non_finite`]), so
//! the training loop can report "NaN at step t in parameter group G, element i" with one read
//! every so often instead of one per step.

use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::{check_buffer, grid_1d, TrainError};
use crate::gpu::GpuContext;

const ADAM_WGSL: &str = include_str!("../../shaders/adam.wgsl");
/// Threads per workgroup; matches `WG` in shaders/adam.wgsl.
const WORKGROUP: u32 = 256;

/// Adam's constants (one optimizer for every parameter group, as in 3DGS).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamOptions {
    /// Decay of the first moment; unitless. torch default `betas[0] = 0.9` (3DGS and gsplat keep
    /// it); SPEC §4.
    pub beta1: f64,
    /// Decay of the second moment; unitless. torch default `betas[1] = 0.999`; SPEC §4.
    pub beta2: f64,
    /// Added to `√v̂`; gradient units. 3DGS `torch.optim.Adam(..., eps=1e-15)` and gsplat's
    /// `eps = 1e-15 / sqrt(batch_size)` at batch 1 (torch's default 1e-8 would damp the tiny
    /// gradients of the means).
    pub eps: f64,
}

impl Default for AdamOptions {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-15,
        }
    }
}

impl AdamOptions {
    fn validate(&self) -> Result<(), TrainError> {
        let beta_ok = |b: f64| b.is_finite() && (0.0..1.0).contains(&b);
        if beta_ok(self.beta1) && beta_ok(self.beta2) && self.eps.is_finite() && self.eps >= 0.0 {
            Ok(())
        } else {
            Err(TrainError::BadAdamOptions(format!(
                "beta1 {} and beta2 {} must lie in [0, 1), eps {} must be finite and ≥ 0",
                self.beta1, self.beta2, self.eps
            )))
        }
    }

    /// `(lr / (1 − β1^t), √(1 − β2^t))` at 1-based step `t`, in f64.
    pub fn bias_corrections(&self, step: u32, lr: f64) -> (f64, f64) {
        let t = f64::from(step);
        let bc1 = 1.0 - self.beta1.powf(t);
        let bc2 = 1.0 - self.beta2.powf(t);
        (lr / bc1, bc2.sqrt())
    }
}

/// A second learning rate for part of a vector: elements `i % period >= head` take `tail_lr`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LrSplit {
    pub period: u32,
    pub head: u32,
    pub tail_lr: f64,
}

/// The learning rate and step number of one Adam step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamStep {
    /// 1-based step count of this parameter group (the `t` of the bias corrections).
    pub step: u32,
    /// Learning rate, parameter units per step.
    pub lr: f64,
}

/// The reference step in place: f64 arithmetic on f32 storage. `m`, `v` start at zero.
pub fn adam_step(
    params: &mut [f32],
    grads: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    step: u32,
    lr: f64,
    options: &AdamOptions,
) -> Result<(), TrainError> {
    let expected = params.len();
    for (which, len) in [("grads", grads.len()), ("m", m.len()), ("v", v.len())] {
        if len != expected {
            return Err(TrainError::LengthMismatch {
                which,
                len,
                expected,
            });
        }
    }
    if step == 0 {
        return Err(TrainError::StepZero);
    }
    options.validate()?;
    let (step_size, bc2_sqrt) = options.bias_corrections(step, lr);
    let (b1, b2) = (options.beta1, options.beta2);
    for i in 0..expected {
        let g = f64::from(grads[i]);
        let m_new = b1 * f64::from(m[i]) + (1.0 - b1) * g;
        let v_new = b2 * f64::from(v[i]) + (1.0 - b2) * g * g;
        m[i] = m_new as f32;
        v[i] = v_new as f32;
        let p = f64::from(params[i]) - step_size * m_new / (v_new.sqrt() / bc2_sqrt + options.eps);
        params[i] = p as f32;
    }
    Ok(())
}

/// `lr(step) = exp((1 − s)·ln(init) + s·ln(final))`, `s = clamp(step / max_steps, 0, 1)`: 3DGS's
/// `get_expon_lr_func` with `lr_delay_steps = 0` (its default for the means), equivalently
/// gsplat's `ExponentialLR(gamma = (final/init)^(1/max_steps))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExponentialSchedule {
    /// Learning rate at step 0.
    pub init: f64,
    /// Learning rate from `max_steps` on.
    pub final_lr: f64,
    /// Steps over which the rate decays.
    pub max_steps: u32,
}

impl ExponentialSchedule {
    /// The learning rate at `step` (3DGS passes its 1-based iteration).
    pub fn lr_at(&self, step: u32) -> f64 {
        if self.init <= 0.0 || self.final_lr <= 0.0 {
            // Log-interpolation needs positive ends; 3DGS returns 0 when both are 0.
            return if self.max_steps == 0 || step >= self.max_steps {
                self.final_lr.max(0.0)
            } else {
                self.init.max(0.0)
            };
        }
        let s = if self.max_steps == 0 {
            1.0
        } else {
            (f64::from(step) / f64::from(self.max_steps)).clamp(0.0, 1.0)
        };
        ((1.0 - s) * self.init.ln() + s * self.final_lr.ln()).exp()
    }
}

/// Learning rates per parameter group (SPEC §4: the 3DGS defaults, since the GloSplat paper's
/// digits were lost). Units: parameter units per step (world units for positions, log-scale,
/// unnormalized quaternion, logit and SH units for the rest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningRates {
    /// Gaussian means: 1.6e-4·extent decaying to 1.6e-6·extent over 30k steps (3DGS
    /// `position_lr_init/final/max_steps` scaled by `spatial_lr_scale` = the scene extent;
    /// gsplat `means_lr = 1.6e-4 × scene_scale`).
    pub means: ExponentialSchedule,
    /// Log-scales: 5e-3 (3DGS `scaling_lr`, gsplat `scales_lr`).
    pub scales: f64,
    /// Quaternions: 1e-3 (3DGS `rotation_lr`, gsplat `quats_lr`).
    pub rotations: f64,
    /// Opacity logits: 5e-2 (SPEC §4; the original 3DGS `opacity_lr`, gsplat `opacities_lr`).
    pub opacities: f64,
    /// SH degree-0 coefficients: 2.5e-3 (3DGS `feature_lr`, gsplat `sh0_lr`).
    pub sh_dc: f64,
    /// SH degree 1–3 coefficients: 2.5e-3 / 20 (3DGS `feature_lr / 20`, gsplat `shN_lr`).
    pub sh_rest: f64,
    /// Camera extrinsics (the se(3) increment ξ): 1e-5, gsplat's `pose_opt_lr`. SPEC §4 marks
    /// it *choose*; not yet measured here.
    pub extrinsics: f64,
    /// Track points of the joint BA term (world units): *choose* (SPEC §4 gives none); until
    /// measured, the means' schedule, since both are world-space positions.
    pub track_points: ExponentialSchedule,
}

impl LearningRates {
    /// The 3DGS defaults for a scene of extent `scene_extent` (3DGS: 1.1 × the largest camera
    /// distance from the cameras' mean centre; world units).
    pub fn for_scene_extent(scene_extent: f64) -> Self {
        let means = ExponentialSchedule {
            init: 1.6e-4 * scene_extent,
            final_lr: 1.6e-6 * scene_extent,
            max_steps: 30_000,
        };
        Self {
            means,
            scales: 5e-3,
            rotations: 1e-3,
            opacities: 5e-2,
            sh_dc: 2.5e-3,
            sh_rest: 2.5e-3 / 20.0,
            extrinsics: 1e-5,
            track_points: means,
        }
    }

    /// The means' learning rate at `step`.
    pub fn means_lr_at(&self, step: u32) -> f64 {
        self.means.lr_at(step)
    }
}

impl Default for LearningRates {
    /// [`Self::for_scene_extent`]`(1.0)`.
    fn default() -> Self {
        Self::for_scene_extent(1.0)
    }
}

/// WGSL `Params` of adam.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct AdamParams {
    step_size: f32,
    bc2_sqrt: f32,
    beta1: f32,
    beta2: f32,
    one_minus_beta1: f32,
    one_minus_beta2: f32,
    eps: f32,
    len: u32,
    base: u32,
    step: u32,
    period: u32,
    head: u32,
    tail_scale: f32,
    _pad: [u32; 3],
}

impl AdamParams {
    /// The fields every chunk of every step shares; the per-step ones are zero.
    fn constants(options: &AdamOptions) -> Self {
        Self {
            beta1: options.beta1 as f32,
            beta2: options.beta2 as f32,
            one_minus_beta1: (1.0 - options.beta1) as f32,
            one_minus_beta2: (1.0 - options.beta2) as f32,
            eps: options.eps as f32,
            ..Self::zeroed()
        }
    }
}

/// The first non-finite gradients a state's steps have seen since its flags were cleared. The
/// parameter group is the one the [`AdamState`] belongs to (one state per group).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonFinite {
    /// Non-finite gradients seen, over all steps (wraps at 2^32).
    pub count: u32,
    /// The earliest step (as passed in [`AdamStep::step`]) with a non-finite gradient.
    pub first_step: u32,
    /// The smallest element index with a non-finite gradient at `first_step`.
    pub first_index: u32,
}

/// Adam's moment buffers for one parameter group of `len` f32, and its non-finite flags.
pub struct AdamState {
    len: u32,
    exp_avg: wgpu::Buffer,
    exp_avg_sq: wgpu::Buffer,
    flags: wgpu::Buffer,
}

impl AdamState {
    /// Zero moments and clear flags for `len` parameters.
    pub fn new(ctx: &GpuContext, len: u32) -> Self {
        let bytes = u64::from(len) * 4;
        Self {
            len,
            exp_avg: ctx.storage_buffer_zeroed("adam m", bytes, wgpu::BufferUsages::empty()),
            exp_avg_sq: ctx.storage_buffer_zeroed("adam v", bytes, wgpu::BufferUsages::empty()),
            flags: ctx.storage_buffer_zeroed("adam flags", 12, wgpu::BufferUsages::empty()),
        }
    }

    pub fn len(&self) -> u32 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// First moments (`len` f32).
    pub fn exp_avg(&self) -> &wgpu::Buffer {
        &self.exp_avg
    }

    /// Second moments (`len` f32).
    pub fn exp_avg_sq(&self) -> &wgpu::Buffer {
        &self.exp_avg_sq
    }

    /// The flags buffer (3 u32, see shaders/adam.wgsl), for callers that gather several groups'
    /// flags into one readback.
    pub fn flags_buffer(&self) -> &wgpu::Buffer {
        &self.flags
    }

    /// Encode clearing the non-finite flags (ordered with the encoder's other commands).
    pub fn clear_flags(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.flags, 0, None);
    }

    /// Decode the 3 u32 of a flags buffer.
    pub fn decode_flags(raw: &[u32]) -> Option<NonFinite> {
        match raw {
            [count, step_key, index_key, ..] if *step_key != 0 => Some(NonFinite {
                count: *count,
                first_step: !*step_key,
                first_index: !*index_key,
            }),
            _ => None,
        }
    }

    /// Read the flags (one sync): `None` if every gradient since the last clear was finite.
    pub fn read_non_finite(&self, ctx: &GpuContext) -> Result<Option<NonFinite>, TrainError> {
        let raw = ctx.read_buffer::<u32>(&self.flags, 3)?;
        Ok(Self::decode_flags(&raw))
    }
}

/// The Adam pipeline and its constants.
pub struct AdamGpu {
    options: AdamOptions,
    pipeline: wgpu::ComputePipeline,
    /// Elements per dispatch: each binding must fit the device's storage binding limit.
    chunk_len: u32,
}

fn binding(buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BindingResource<'_> {
    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
        buffer,
        offset,
        size: wgpu::BufferSize::new(size),
    })
}

impl AdamGpu {
    /// The pipeline with the default [`AdamOptions`].
    pub fn new(ctx: &GpuContext) -> Result<Self, TrainError> {
        Self::with_options(ctx, AdamOptions::default())
    }

    pub fn with_options(ctx: &GpuContext, options: AdamOptions) -> Result<Self, TrainError> {
        options.validate()?;
        let pipeline = ctx.compute_pipeline("adam", ADAM_WGSL, "adam_step")?;
        let limit_elements = ctx.limits().max_storage_buffer_binding_size / 4;
        let chunk_len = (limit_elements / u64::from(WORKGROUP) * u64::from(WORKGROUP))
            .min(u64::from(u32::MAX / WORKGROUP * WORKGROUP)) as u32;
        Ok(Self {
            options,
            pipeline,
            chunk_len: chunk_len.max(WORKGROUP),
        })
    }

    pub fn options(&self) -> &AdamOptions {
        &self.options
    }

    /// Cap the elements per dispatch (rounded down to a multiple of 256, at least 256). Vectors
    /// longer than the device's storage binding limit are always split; this lets tests split
    /// small ones.
    pub fn set_max_chunk_len(&mut self, len: u32) {
        self.chunk_len = (len / WORKGROUP * WORKGROUP).clamp(WORKGROUP, self.chunk_len);
    }

    /// Encode one step of `params` (updated in place) with `grads`, both `state.len()` f32 in
    /// STORAGE buffers. Only encodes.
    pub fn encode_step(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        params: &wgpu::Buffer,
        grads: &wgpu::Buffer,
        state: &AdamState,
        step: AdamStep,
    ) -> Result<(), TrainError> {
        self.encode(ctx, encoder, params, grads, state, step, None)
    }

    /// As [`Self::encode_step`], with elements `i % split.period >= split.head` at
    /// `split.tail_lr` instead of `step.lr` (the SH buffer: DC at `sh_dc`, the rest at
    /// `sh_rest`).
    #[allow(clippy::too_many_arguments)]
    pub fn encode_step_split(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        params: &wgpu::Buffer,
        grads: &wgpu::Buffer,
        state: &AdamState,
        step: AdamStep,
        split: LrSplit,
    ) -> Result<(), TrainError> {
        if split.period == 0 || !(split.tail_lr.is_finite() && step.lr > 0.0) {
            return Err(TrainError::BadAdamOptions(format!(
                "learning-rate split needs period > 0 and lr > 0 (got period {}, lr {}, tail \
                 lr {})",
                split.period, step.lr, split.tail_lr
            )));
        }
        self.encode(ctx, encoder, params, grads, state, step, Some(split))
    }

    #[allow(clippy::too_many_arguments)]
    fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        params: &wgpu::Buffer,
        grads: &wgpu::Buffer,
        state: &AdamState,
        step: AdamStep,
        split: Option<LrSplit>,
    ) -> Result<(), TrainError> {
        if step.step == 0 {
            return Err(TrainError::StepZero);
        }
        if state.len == 0 {
            return Ok(());
        }
        check_step_buffers(params, grads, state)?;
        let (step_size, bc2_sqrt) = self.options.bias_corrections(step.step, step.lr);
        let device = ctx.device();
        let max_dim = ctx.limits().max_compute_workgroups_per_dimension;
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("adam"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        let mut base = 0u32;
        // One dispatch per chunk: each binding must fit the device's storage binding limit.
        while base < state.len {
            let len = (state.len - base).min(self.chunk_len);
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("adam params"),
                contents: bytemuck::bytes_of(&AdamParams {
                    step_size: step_size as f32,
                    bc2_sqrt: bc2_sqrt as f32,
                    len,
                    base,
                    step: step.step,
                    period: split.map_or(0, |s| s.period),
                    head: split.map_or(0, |s| s.head),
                    tail_scale: split.map_or(1.0, |s| (s.tail_lr / step.lr) as f32),
                    ..AdamParams::constants(&self.options)
                }),
                usage: wgpu::BufferUsages::STORAGE,
            });
            let chunk = (u64::from(base) * 4, u64::from(len) * 4);
            let bind_group = self.chunk_bind_group(device, &uniform, params, grads, state, chunk);
            let (x, y) = grid_1d(len.div_ceil(WORKGROUP), max_dim);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(x, y, 1);
            base += len;
        }
        Ok(())
    }

    /// The bind group of one chunk, `(offset, size)` bytes into each per-element buffer.
    fn chunk_bind_group(
        &self,
        device: &wgpu::Device,
        uniform: &wgpu::Buffer,
        params: &wgpu::Buffer,
        grads: &wgpu::Buffer,
        state: &AdamState,
        (offset, size): (u64, u64),
    ) -> wgpu::BindGroup {
        let resources = [
            uniform.as_entire_binding(),
            binding(params, offset, size),
            binding(grads, offset, size),
            binding(&state.exp_avg, offset, size),
            binding(&state.exp_avg_sq, offset, size),
            // The flags are per group, not per element: every chunk binds all 3 u32.
            state.flags.as_entire_binding(),
        ];
        let entries: Vec<wgpu::BindGroupEntry> = (0u32..)
            .zip(resources)
            .map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource })
            .collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("adam"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }
}

/// `params` and `grads` must hold `state.len()` f32 and be distinct buffers (wgpu would reject
/// the read-only and read-write bindings of one buffer with a panic).
fn check_step_buffers(
    params: &wgpu::Buffer,
    grads: &wgpu::Buffer,
    state: &AdamState,
) -> Result<(), TrainError> {
    let bytes = u64::from(state.len) * 4;
    check_buffer("params", params, bytes)?;
    check_buffer("grads", grads, bytes)?;
    if params == grads {
        return Err(TrainError::AliasedBuffers {
            written: "params",
            read: "grads",
        });
    }
    Ok(())
}

/// What [`adam_on_gpu`] read back.
#[derive(Debug, Clone, PartialEq)]
pub struct AdamGpuRun {
    pub params: Vec<f32>,
    pub exp_avg: Vec<f32>,
    pub exp_avg_sq: Vec<f32>,
    pub non_finite: Option<NonFinite>,
}

/// Run `grads_per_step.len()` steps (numbered 1, 2, …, learning rate `lr_at(step)`) from zero
/// moments, all encoded in one submission, and read everything back (one sync): for tests.
pub fn adam_on_gpu(
    ctx: &GpuContext,
    adam: &AdamGpu,
    params: &[f32],
    grads_per_step: &[Vec<f32>],
    lr_at: impl Fn(u32) -> f64,
) -> Result<AdamGpuRun, TrainError> {
    let len = u32::try_from(params.len()).map_err(|_| TrainError::LengthMismatch {
        which: "params",
        len: params.len(),
        expected: u32::MAX as usize,
    })?;
    for grads in grads_per_step {
        if grads.len() != params.len() {
            return Err(TrainError::LengthMismatch {
                which: "grads",
                len: grads.len(),
                expected: params.len(),
            });
        }
    }
    let params_buf =
        ctx.storage_buffer_from_slice("adam params", params, wgpu::BufferUsages::empty());
    let state = AdamState::new(ctx, len);
    let grads_bufs: Vec<wgpu::Buffer> = grads_per_step
        .iter()
        .map(|g| ctx.storage_buffer_from_slice("adam grads", g, wgpu::BufferUsages::empty()))
        .collect();
    let mut encoder = ctx.encoder("adam_on_gpu");
    // Fresh buffers from wgpu are zeroed; clear anyway so the flags' meaning does not rest on it.
    state.clear_flags(&mut encoder);
    for (k, grads) in grads_bufs.iter().enumerate() {
        let step = k as u32 + 1;
        adam.encode_step(
            ctx,
            &mut encoder,
            &params_buf,
            grads,
            &state,
            AdamStep {
                step,
                lr: lr_at(step),
            },
        )?;
    }
    let n = u64::from(len);
    let reads = ctx.submit_and_read::<u32>(
        encoder,
        &[
            (&params_buf, n),
            (state.exp_avg(), n),
            (state.exp_avg_sq(), n),
            (state.flags_buffer(), 3),
        ],
    )?;
    let floats = |raw: &[u32]| raw.iter().map(|&bits| f32::from_bits(bits)).collect();
    Ok(AdamGpuRun {
        params: floats(&reads[0]),
        exp_avg: floats(&reads[1]),
        exp_avg_sq: floats(&reads[2]),
        non_finite: AdamState::decode_flags(&reads[3]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_by_lr_against_the_gradient_sign() {
        // At t = 1, m̂ = g and √v̂ = |g|: the step is lr·sign(g) whatever |g| (ε ≪ |g|).
        let mut params = [1.0f32, -2.0, 0.5];
        let grads = [3.0f32, -1e-4, 0.0];
        let (mut m, mut v) = ([0.0f32; 3], [0.0f32; 3]);
        adam_step(
            &mut params,
            &grads,
            &mut m,
            &mut v,
            1,
            0.01,
            &AdamOptions::default(),
        )
        .expect("step");
        assert!((params[0] - 0.99).abs() < 1e-7);
        assert!((params[1] - (-1.99)).abs() < 1e-6);
        assert_eq!(params[2], 0.5, "zero gradient, zero moments: no move");
        assert!((m[0] - 0.3).abs() < 1e-7 && (v[0] - 9e-3).abs() < 1e-9);
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut params = [0.0f32; 2];
        let (mut m, mut v) = ([0.0f32; 2], [0.0f32; 2]);
        let options = AdamOptions::default();
        assert!(matches!(
            adam_step(&mut params, &[1.0], &mut m, &mut v, 1, 0.1, &options),
            Err(TrainError::LengthMismatch { which: "grads", .. })
        ));
        assert!(matches!(
            adam_step(&mut params, &[1.0, 1.0], &mut m, &mut v, 0, 0.1, &options),
            Err(TrainError::StepZero)
        ));
        let bad = AdamOptions {
            beta1: 1.0,
            ..options
        };
        assert!(matches!(
            adam_step(&mut params, &[1.0, 1.0], &mut m, &mut v, 1, 0.1, &bad),
            Err(TrainError::BadAdamOptions(_))
        ));
    }

    #[test]
    fn means_schedule_decays_log_linearly() {
        let rates = LearningRates::for_scene_extent(4.0);
        let means = rates.means;
        assert!((means.lr_at(0) - 6.4e-4).abs() < 1e-18);
        assert!((means.lr_at(30_000) - 6.4e-6).abs() < 1e-18);
        assert_eq!(means.lr_at(90_000), means.lr_at(30_000));
        // Halfway the geometric mean of the ends.
        assert!((means.lr_at(15_000) - 6.4e-5).abs() < 1e-15);
        // A constant factor per step: gsplat's ExponentialLR gamma = 0.01^(1/30000).
        let gamma = 0.01f64.powf(1.0 / 30_000.0);
        assert!((means.lr_at(101) / means.lr_at(100) - gamma).abs() < 1e-12);
        assert_eq!(rates.sh_rest, 1.25e-4);
    }

    #[test]
    fn flags_decode() {
        assert_eq!(AdamState::decode_flags(&[0, 0, 0]), None);
        assert_eq!(
            AdamState::decode_flags(&[2, !7u32, !40u32]),
            Some(NonFinite {
                count: 2,
                first_step: 7,
                first_index: 40
            })
        );
    }
}
