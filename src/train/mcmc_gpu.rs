//! 3DGS-MCMC per-step work on the GPU scene buffers (SPEC §4, gsplat's `MCMCStrategy`): the
//! opacity and scale regularizer gradients (added before Adam) and the covariance-shaped noise on
//! the means (added after Adam). Relocation and growth happen every 100 steps on the CPU.
//!
//! The noise draws come from a counter-based hash of `(seed, step, entry)`, so a run resumed
//! from a checkpoint draws exactly what the uninterrupted run would have, and the CPU twin
//! ([`perturb_means_cpu`]) reproduces the GPU's draws for testing.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Matrix3, Vector3};

use crate::gpu::{buffer_entry, workgroup_grid, GpuContext, GpuError};
use crate::splat::gaussians::{normalize_quat, quat_to_rotation, sigmoid};
use crate::splat::gpu::layout::{SceneArrays, SceneBuffers};

const WGSL: &str = include_str!("../../shaders/mcmc.wgsl");
const WORKGROUP: u32 = 256;

/// The MCMC regularizers and noise, gsplat `MCMCStrategy` / `simple_trainer` defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct McmcStepOptions {
    /// λ_o of `λ_o · mean(opacity)` (gsplat `opacity_reg` 0.01).
    pub opacity_reg: f64,
    /// λ_Σ of `λ_Σ · mean(scale)` over all Gaussians and axes (gsplat `scale_reg` 0.01).
    pub scale_reg: f64,
    /// Multiplies the means' learning rate to scale the noise (gsplat `noise_lr` 5e5).
    pub noise_lr: f64,
}

impl Default for McmcStepOptions {
    fn default() -> Self {
        Self {
            opacity_reg: 0.01,
            scale_reg: 0.01,
            noise_lr: 5e5,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct McmcUniforms {
    num_gaussians: u32,
    seed: u32,
    step: u32,
    _pad: u32,
    opacity_reg_per_gaussian: f32,
    scale_reg_per_entry: f32,
    noise_scale: f32,
    _pad1: f32,
}

impl McmcUniforms {
    fn new(n: usize, seed: u32, step: u32, lr_means: f64, options: &McmcStepOptions) -> Self {
        let n_f = n.max(1) as f64;
        Self {
            num_gaussians: n as u32,
            seed,
            step,
            _pad: 0,
            opacity_reg_per_gaussian: (options.opacity_reg / n_f) as f32,
            scale_reg_per_entry: (options.scale_reg / (3.0 * n_f)) as f32,
            noise_scale: (lr_means * options.noise_lr) as f32,
            _pad1: 0.0,
        }
    }
}

/// Which noise to draw: the run's seed, the training step, and the means' learning rate then.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseDraw {
    pub seed: u32,
    pub step: u32,
    pub lr_means: f64,
}

/// The two kernels, created once per context.
pub struct McmcKernels {
    regularize: wgpu::ComputePipeline,
    perturb: wgpu::ComputePipeline,
}

impl McmcKernels {
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        let module = ctx.shader_module("mcmc", WGSL)?;
        Ok(Self {
            regularize: ctx.compute_pipeline_from_module(
                "mcmc",
                &module,
                "add_regularizer_grads",
            )?,
            perturb: ctx.compute_pipeline_from_module("mcmc", &module, "perturb_means")?,
        })
    }

    /// Encodes `grads += ∇(λ_o mean(o) + λ_Σ mean(s))`.
    pub fn encode_regularizer_grads(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneBuffers,
        grads: &SceneBuffers,
        options: &McmcStepOptions,
    ) {
        let uniforms = McmcUniforms::new(scene.num_gaussians, 0, 0, 0.0, options);
        // Bindings the entry point uses (wgpu derives the layout from them).
        self.encode(
            ctx,
            encoder,
            &self.regularize,
            &[2, 4, 5, 6],
            scene,
            grads,
            uniforms,
        );
    }

    /// Encodes `means += Σ ε · sigmoid(−100 (o − 0.005)) · lr_means · noise_lr`, ε drawn from
    /// `(seed, step)`.
    pub fn encode_perturb_means(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneBuffers,
        grads: &SceneBuffers,
        draw: NoiseDraw,
        options: &McmcStepOptions,
    ) {
        let NoiseDraw {
            seed,
            step,
            lr_means,
        } = draw;
        let uniforms = McmcUniforms::new(scene.num_gaussians, seed, step, lr_means, options);
        self.encode(
            ctx,
            encoder,
            &self.perturb,
            &[1, 2, 3, 4],
            scene,
            grads,
            uniforms,
        );
    }

    #[allow(clippy::too_many_arguments)]
    fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bindings: &[u32],
        scene: &SceneBuffers,
        grads: &SceneBuffers,
        uniforms: McmcUniforms,
    ) {
        if scene.num_gaussians == 0 {
            return;
        }
        let uniform = wgpu::util::DeviceExt::create_buffer_init(
            ctx.device(),
            &wgpu::util::BufferInitDescriptor {
                label: Some("mcmc uniforms"),
                contents: bytemuck::bytes_of(&uniforms),
                usage: wgpu::BufferUsages::UNIFORM,
            },
        );
        let buffers = [
            &uniform,
            &scene.means,
            &scene.log_scales,
            &scene.quats,
            &scene.opacity_logits,
            &grads.log_scales,
            &grads.opacity_logits,
        ];
        let entries: Vec<_> = std::iter::once(0)
            .chain(bindings.iter().copied())
            .map(|b| buffer_entry(b, buffers[b as usize]))
            .collect();
        let bind_group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("mcmc"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let groups = (scene.num_gaussians as u32).div_ceil(WORKGROUP);
        let (x, y) = workgroup_grid(groups, ctx.limits().max_compute_workgroups_per_dimension);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("mcmc"),
            timestamp_writes: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// PCG-RXS-M-XS 32-bit hash (Jarzynski & Olano, "Hash Functions for GPU Rendering", 2020).
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

fn uniform01(h: u32) -> f64 {
    ((h >> 8) as f64 + 0.5) / 16_777_216.0
}

/// The standard normal draw the GPU makes for `entry` (= 3·Gaussian + axis) at `step`.
pub fn normal_sample(seed: u32, step: u32, entry: u32) -> f64 {
    let base = pcg_hash(seed ^ pcg_hash(step ^ pcg_hash(entry)));
    let u1 = uniform01(base);
    let u2 = uniform01(pcg_hash(base));
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// CPU twin of [`McmcKernels::encode_regularizer_grads`].
pub fn regularizer_grads_cpu(
    scene: &SceneArrays,
    grads: &mut SceneArrays,
    options: &McmcStepOptions,
) {
    let n = scene.opacity_logits.len();
    let u = McmcUniforms::new(n, 0, 0, 0.0, options);
    for i in 0..n {
        let o = sigmoid(scene.opacity_logits[i] as f64);
        grads.opacity_logits[i] += (u.opacity_reg_per_gaussian as f64 * o * (1.0 - o)) as f32;
        for k in 0..3 {
            let s = (scene.log_scales[3 * i + k] as f64).exp();
            grads.log_scales[3 * i + k] += (u.scale_reg_per_entry as f64 * s) as f32;
        }
    }
}

/// CPU twin of [`McmcKernels::encode_perturb_means`] (f64 arithmetic, same draws).
pub fn perturb_means_cpu(scene: &mut SceneArrays, draw: NoiseDraw, options: &McmcStepOptions) {
    let NoiseDraw {
        seed,
        step,
        lr_means,
    } = draw;
    let n = scene.opacity_logits.len();
    let noise_scale = lr_means * options.noise_lr;
    for i in 0..n {
        let o = sigmoid(scene.opacity_logits[i] as f64);
        let gate = 1.0 / (1.0 + (100.0 * (o - 0.005)).exp());
        let q = &scene.quats[4 * i..4 * i + 4];
        let q = [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64];
        if q.iter().map(|v| v * v).sum::<f64>() <= 0.0 || gate == 0.0 {
            continue;
        }
        let r = quat_to_rotation(&normalize_quat(q));
        let s = Vector3::from_fn(|k, _| (scene.log_scales[3 * i + k] as f64).exp());
        let cov: Matrix3<f64> = r * Matrix3::from_diagonal(&s.component_mul(&s)) * r.transpose();
        let eps = Vector3::from_fn(|k, _| normal_sample(seed, step, (3 * i + k) as u32));
        let noise = cov * eps * (gate * noise_scale);
        if noise.iter().all(|v| v.is_finite()) {
            for k in 0..3 {
                scene.means[3 * i + k] += noise[k] as f32;
            }
        }
    }
}
