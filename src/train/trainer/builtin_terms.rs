//! The terms every run has: L1 + SSIM ([`Photometric`]), the MCMC regularizers
//! ([`McmcRegularizers`]) and the Huber reprojection loss on the track points ([`JointBa`]).

use super::terms::{GpuInputs, HostGrads, HostInputs, Readbacks, Term, TermStage};
use super::TrainingError;
use crate::gpu::GpuContext;
use crate::train::joint_ba::{self, JointBaOptions};
use crate::train::loss::LossOptions;
use crate::train::loss_gpu::PhotometricLoss;
use crate::train::mcmc::McmcOptions;
use crate::train::mcmc_gpu::McmcKernels;

/// `(1 − λ)·L1 + λ·(1 − SSIM)` of the render against the photo (SPEC §4): writes the RGBA
/// cotangent of the view's size.
pub struct Photometric {
    /// One kernel per view size.
    losses: Vec<((usize, usize), PhotometricLoss)>,
}

impl Photometric {
    pub const NAME: &'static str = "photometric";

    pub fn new(
        ctx: &GpuContext,
        sizes: &[(usize, usize)],
        options: &LossOptions,
    ) -> Result<Self, TrainingError> {
        let mut losses = Vec::new();
        for &size in sizes {
            let loss = PhotometricLoss::with_options(ctx, size.0 as u32, size.1 as u32, options)?;
            losses.push((size, loss));
        }
        Ok(Self { losses })
    }
}

impl Term for Photometric {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn stage(&self) -> TermStage {
        TermStage::Image
    }

    fn encode<'a>(
        &'a self,
        inputs: &GpuInputs<'a>,
        encoder: &mut wgpu::CommandEncoder,
        reads: &mut Readbacks<'a>,
    ) -> Result<(), TrainingError> {
        let size = (inputs.camera.width, inputs.camera.height);
        let loss = self
            .losses
            .iter()
            .find(|(s, _)| *s == size)
            .map(|(_, l)| l)
            .ok_or(TrainingError::NoKernelForSize(size.0, size.1))?;
        loss.encode(
            encoder,
            inputs.rendered.rgba,
            inputs.target,
            inputs.cotangents.rgba,
            inputs.log,
        )?;
        if inputs.log {
            reads.push(Self::NAME, loss.value_buffer(), 1);
        }
        Ok(())
    }
}

/// `λ_o·mean(o) + λ_Σ·mean(s)` (3DGS-MCMC, [`crate::train::mcmc`]): adds to the opacity and
/// scale gradients.
pub struct McmcRegularizers {
    kernels: McmcKernels,
    options: McmcOptions,
}

impl McmcRegularizers {
    pub const NAME: &'static str = "mcmc_regularizers";

    pub fn new(ctx: &GpuContext, options: &McmcOptions) -> Result<Self, TrainingError> {
        Ok(Self {
            kernels: McmcKernels::new(ctx)?,
            options: options.clone(),
        })
    }
}

impl Term for McmcRegularizers {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn stage(&self) -> TermStage {
        TermStage::Parameters
    }

    fn encode<'a>(
        &'a self,
        inputs: &GpuInputs<'a>,
        encoder: &mut wgpu::CommandEncoder,
        _reads: &mut Readbacks<'a>,
    ) -> Result<(), TrainingError> {
        self.kernels.encode_regularizer_grads(
            inputs.ctx,
            encoder,
            &inputs.params.scene,
            &inputs.params.scene_grads,
            &self.options,
        );
        Ok(())
    }
}

/// λ_BA · Huber reprojection loss of the track points in every pose (SPEC §4, on the CPU).
pub struct JointBa {
    options: JointBaOptions,
}

impl JointBa {
    pub const NAME: &'static str = "joint_ba";

    pub fn new(options: &JointBaOptions) -> Self {
        Self {
            options: options.clone(),
        }
    }
}

impl Term for JointBa {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn stage(&self) -> TermStage {
        TermStage::Host
    }

    fn host(
        &self,
        inputs: &HostInputs<'_>,
        grads: &mut HostGrads,
    ) -> Result<Option<f64>, TrainingError> {
        if inputs.tracks.observations.is_empty() {
            return Ok(None);
        }
        let ba = joint_ba::evaluate(
            inputs.tracks,
            inputs.cam_from_world,
            inputs.points_world,
            &self.options,
        )?;
        for (sum, g) in grads.cam_from_world.iter_mut().zip(&ba.grad_cam_from_world) {
            for (s, v) in sum.iter_mut().zip(g) {
                *s += v;
            }
        }
        match &mut grads.points_world {
            Some(sum) => sum
                .iter_mut()
                .zip(&ba.grad_points_world)
                .for_each(|(s, g)| *s += g),
            None => grads.points_world = Some(ba.grad_points_world),
        }
        Ok(Some(ba.loss))
    }
}
