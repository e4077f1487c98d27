//! Wall time per phase of the training loop ([`PhaseTimes`]) and the `--bench` phase syncs.

use std::time::Instant;

use serde::Serialize;

use crate::gpu::GpuContext;

/// Wall time per phase, seconds, summed over the steps.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PhaseTimes {
    /// Projection, binning (its sync) and rasterization submit; with
    /// [`TrainOptions::phase_syncs`](super::TrainOptions::phase_syncs) also the rasterization itself.
    pub render_forward: f64,
    /// The GPU terms, backward, Adam, noise: encoded together, timed to their sync (without
    /// phase syncs this also holds the forward's rasterization, which runs in the same wait).
    pub loss_backward_adam: f64,
    /// Per term, in step order: GPU terms with phase syncs only (their share of
    /// `loss_backward_adam`), host terms always (their share of `bundle_adjustment`).
    pub terms: Vec<super::terms::TermTime>,
    /// With phase syncs only: the renderer backward, and Adam + noise + the readbacks.
    pub backward: Option<f64>,
    pub adam: Option<f64>,
    /// The host terms (L_BA) and the pose and track-point updates (CPU).
    pub bundle_adjustment: f64,
    pub densification: f64,
    pub checkpoints: f64,
}

impl PhaseTimes {
    /// Adds the phase-sync times of one step's backward and optimizer.
    pub(super) fn add_phases(&mut self, backward: Option<f64>, adam: Option<f64>) {
        for (total, t) in [(&mut self.backward, backward), (&mut self.adam, adam)] {
            if let Some(t) = t {
                *total = Some(total.unwrap_or(0.0) + t);
            }
        }
    }
}

/// Phase timing for [`TrainOptions::phase_syncs`]: each lap submits the phase's encoder and
/// waits for it; off, it does nothing (the phases share the step's one submit).
pub(super) struct PhaseClock {
    on: bool,
    start: Instant,
}

impl PhaseClock {
    pub(super) fn new(on: bool) -> Self {
        Self {
            on,
            start: Instant::now(),
        }
    }

    /// Ends the phase encoded so far in `encoder` (replaced by a fresh one), adding its time.
    pub(super) fn lap(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        total: &mut Option<f64>,
    ) -> Result<(), crate::gpu::GpuError> {
        if self.on {
            let done = std::mem::replace(encoder, ctx.encoder("train step"));
            ctx.submit_and_wait(done)?;
            self.stop(total);
            self.start = Instant::now();
        }
        Ok(())
    }

    /// Adds the time since the last lap (the caller has waited for the phase).
    pub(super) fn stop(&self, total: &mut Option<f64>) {
        if self.on {
            *total = Some(total.unwrap_or(0.0) + self.start.elapsed().as_secs_f64());
        }
    }
}
