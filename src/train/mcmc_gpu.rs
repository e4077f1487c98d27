//! 3DGS-MCMC per-step work on the GPU scene buffers (SPEC §4, gsplat's `MCMCStrategy`): the
//! opacity and scale regularizer gradients (added before Adam) and the covariance-shaped noise on
//! the means (added after Adam), with the options of [`super::mcmc::McmcOptions`]. Relocation
//! and growth happen every 100 steps on the CPU.
//!
//! The noise draws come from a counter-based hash of `(seed, step, entry)` ([`normal_sample`]),
//! so a run resumed from a checkpoint draws exactly what the uninterrupted run would have, and
//! the CPU twins in [`super::mcmc`] (`add_regularizer_grads`, `inject_position_noise`) compute
//! what the kernels compute.

use super::mcmc::McmcOptions;
use crate::gpu::{buffer_entry, workgroup_grid, GpuContext, GpuError};
use crate::splat::gpu::layout::SceneBuffers;
use bytemuck::{Pod, Zeroable};

const WGSL: &str = include_str!("../../shaders/mcmc.wgsl");
const WORKGROUP: u32 = 256;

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
    gate_sharpness: f32,
    gate_opacity: f32,
    _pad1: [f32; 3],
}

impl McmcUniforms {
    fn new(n: usize, seed: u32, step: u32, lr_means: f64, options: &McmcOptions) -> Self {
        let n_f = n.max(1) as f64;
        Self {
            num_gaussians: n as u32,
            seed,
            step,
            _pad: 0,
            opacity_reg_per_gaussian: (options.opacity_reg / n_f) as f32,
            scale_reg_per_entry: (options.scale_reg / (3.0 * n_f)) as f32,
            noise_scale: (lr_means * options.noise_lr) as f32,
            gate_sharpness: options.noise_gate_sharpness as f32,
            gate_opacity: options.noise_gate_opacity as f32,
            _pad1: [0.0; 3],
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
        options: &McmcOptions,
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
        options: &McmcOptions,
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
                usage: wgpu::BufferUsages::STORAGE,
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
