//! The parameter updates of a step: Adam on every group and the MCMC noise (GPU), the host
//! terms and the pose and track-point updates (CPU), and the MCMC refinement.

use nalgebra::Vector3;

use super::super::adam::{AdamState, AdamStep, NonFinite};
use super::super::mcmc;
use super::super::mcmc_gpu::NoiseDraw;
use super::super::params::{ParamArrays, MEANS};
use super::groups::ParamBuffers;
use super::terms::{add_term_time, HostGrads, HostInputs, ReadResults, Readbacks, TermStage};
use super::{Trainer, TrainingError, MERGED_MEANS, POSE_GRAD};

fn flags_name(group: &str) -> String {
    format!("adam_flags.{group}")
}

impl<'a> Trainer<'a> {
    /// Whether the track points are the Gaussian means (`--merge-tracks` with L_BA on).
    pub(super) fn merged_tracks(&self) -> bool {
        self.options.merge_tracks && self.options.joint_ba_enabled
    }

    /// Adam on every group at its rule's rate, the MCMC position noise, and the readbacks of
    /// the pose gradient, Adam's flags and (merged tracks) the means.
    pub(super) fn encode_optimizer<'s>(
        &'s self,
        t: u32,
        encoder: &mut wgpu::CommandEncoder,
        reads: &mut Readbacks<'s>,
    ) -> Result<(), TrainingError> {
        let ctx = self.ctx;
        let params = &self.state.params;
        for (g, group) in params.groups.iter().enumerate() {
            let (lr, split) = group.lr.rate(&self.lr, t, group.stride);
            let step = AdamStep { step: t, lr };
            let (values, grads, state) = (&params.values[g], &params.grads[g], &params.adam[g]);
            match split {
                Some(split) => self
                    .adam
                    .encode_step_split(ctx, encoder, values, grads, state, step, split)?,
                None => self
                    .adam
                    .encode_step(ctx, encoder, values, grads, state, step)?,
            }
        }
        self.noise.encode_perturb_means(
            ctx,
            encoder,
            &params.scene,
            &params.scene_grads,
            NoiseDraw {
                seed: self.options.seed as u32,
                step: t,
                lr_means: self.lr.means_lr_at(t),
            },
            &self.options.mcmc,
        );
        reads.push(POSE_GRAD, self.renderer.pose_grad_buffer(), 6);
        for (group, state) in params.groups.iter().zip(&params.adam) {
            reads.push(flags_name(group.name), state.flags_buffer(), 3);
        }
        if self.merged_tracks() {
            let means = params.scene.num_gaussians as u64 * 3;
            reads.push(MERGED_MEANS, &params.scene.means, means);
        }
        Ok(())
    }

    /// The first group whose Adam step met a non-finite gradient, as an error.
    pub(super) fn check_adam_flags(
        &self,
        t: u32,
        results: &ReadResults,
    ) -> Result<(), TrainingError> {
        for group in &self.state.params.groups {
            let flags = results.words(&flags_name(group.name)).unwrap_or_default();
            if let Some(NonFinite { first_index, .. }) = AdamState::decode_flags(flags) {
                return Err(TrainingError::NonFinite {
                    step: t,
                    group: group.name,
                    index: first_index,
                    gaussian: first_index / group.stride as u32,
                });
            }
        }
        Ok(())
    }

    /// The CPU half of step `t`: the host terms, the view's photometric pose gradient, Adam on
    /// poses and track points; with merged tracks the means are the points before and after.
    pub(super) fn host_stage(
        &mut self,
        t: u32,
        view: usize,
        photometric_pose: [f64; 6],
        merged_means: Option<Vec<u32>>,
    ) -> Result<(), TrainingError> {
        if !photometric_pose.iter().all(|v| v.is_finite()) {
            return Err(TrainingError::NonFinitePose {
                step: t,
                view: self.views[view].name.clone(),
            });
        }
        let mut means: Option<Vec<f32>> =
            merged_means.map(|words| words.into_iter().map(f32::from_bits).collect());
        if let Some(means) = &means {
            self.points_from_means(means);
        }
        let mut grads = HostGrads {
            cam_from_world: vec![[0.0; 6]; self.views.len()],
            points_world: None,
        };
        let inputs = HostInputs {
            step: t,
            view,
            tracks: &self.tracks,
            cam_from_world: &self.state.cam_from_world,
            points_world: &self.state.points_world,
        };
        for term in &self.terms {
            if term.runs_in(TermStage::Host) && term.schedule().is_active(t) {
                let start = std::time::Instant::now();
                term.host(&inputs, &mut grads)?;
                add_term_time(
                    &mut self.times.terms,
                    term.name(),
                    start.elapsed().as_secs_f64(),
                );
            }
        }
        for (g, p) in grads.cam_from_world[view].iter_mut().zip(photometric_pose) {
            *g += p;
        }
        self.step_poses_and_points(t, &grads)?;
        if let Some(means) = &mut means {
            for (k, x) in self.state.points_world.iter().enumerate() {
                for c in 0..3 {
                    means[3 * k + c] = x[c] as f32;
                }
            }
            let buffer = &self.state.params.scene.means;
            self.ctx
                .queue()
                .write_buffer(buffer, 0, bytemuck::cast_slice(means));
        }
        Ok(())
    }

    fn step_poses_and_points(&mut self, t: u32, grads: &HostGrads) -> Result<(), TrainingError> {
        if t > self.state.pose_adam.options.start_step {
            let pose_lr_scale = self.state.pose_adam.options.lr_scale_at(t);
            self.state.pose_adam.step(
                &mut self.state.cam_from_world,
                &grads.cam_from_world,
                pose_lr_scale,
            )?;
        }
        if let Some(point_grads) = &grads.points_world {
            let schedule = self.lr.track_points;
            let scale = schedule.lr_at(t) / schedule.init.max(f64::MIN_POSITIVE);
            self.state
                .point_adam
                .step(&mut self.state.points_world, point_grads, scale)?;
        }
        Ok(())
    }

    /// `--merge-tracks`: X_k ← the mean of Gaussian `k` (`means` packed xyz).
    pub(super) fn points_from_means(&mut self, means: &[f32]) {
        for (k, x) in self.state.points_world.iter_mut().enumerate() {
            if let Some(m) = means.get(3 * k..3 * k + 3) {
                *x = Vector3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
            }
        }
    }

    /// Downloads every group and its Adam moments, relocates and grows (MCMC), uploads them.
    pub(super) fn refine(&mut self) -> Result<(), TrainingError> {
        let ctx = self.ctx;
        let mut arrays: ParamArrays = self.state.params.download(ctx)?;
        let (mut m, mut v) = self.state.params.download_moments(ctx)?;
        let report = mcmc::refine(&mut arrays, &self.options.mcmc, &mut self.state.rng)?;
        mcmc::reset_moments(&mut m, &report)?;
        mcmc::reset_moments(&mut v, &report)?;
        self.state.params = ParamBuffers::upload(ctx, &arrays, Some((&m, &v)))?;
        if self.merged_tracks() {
            let means = arrays.get(MEANS).cloned().unwrap_or_default();
            self.points_from_means(&means);
        }
        Ok(())
    }
}
