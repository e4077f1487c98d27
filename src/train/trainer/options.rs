//! [`TrainOptions`]: every option of a training run, with its default and source.

use serde::{Deserialize, Serialize};

use super::super::adam::AdamOptions;
use super::super::joint_ba::JointBaOptions;
use super::super::loss::LossOptions;
use super::super::mcmc::McmcOptions;
use super::super::mesh_loop::MeshLoopOptions;
use super::super::pose_update::PoseAdamOptions;
use super::super::pre_bundle::PreBundleOptions;
use super::super::split::SplitOptions;
use crate::splat::camera::RenderOptions;

/// Options of a training run; defaults are 3DGS / gsplat's unless a field says otherwise. The
/// one source of the defaults: `glomesh train` takes its flags' defaults from here, and
/// `glomesh train --dump-config` prints them ([`crate::train::config::TrainConfig`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainOptions {
    /// Optimizer steps (3DGS trains 30k; a shorter default fits this machine's lavapipe).
    pub steps: u32,
    /// Seeds the view order, MCMC sampling and the mean noise.
    pub seed: u64,
    pub render: RenderOptions,
    pub loss: LossOptions,
    pub adam: AdamOptions,
    pub mcmc: McmcOptions,
    pub joint_ba: JointBaOptions,
    pub pose: PoseAdamOptions,
    pub split: SplitOptions,
    /// The Ceres bundle adjustment of poses and track points before a joint run
    /// ([`super::super::pre_bundle`]); not run with `--no-joint-ba` or `--freeze-poses`.
    pub pre_bundle: PreBundleOptions,
    /// The mesh in the loop (`--mesh`, [`super::super::mesh_loop`]); off by default.
    pub mesh: MeshLoopOptions,
    /// `--no-joint-ba`: no L_BA; poses follow the photometric gradient alone.
    pub joint_ba_enabled: bool,
    /// `--merge-tracks` (SPEC §4 ablation): the track points ARE the centres of the Gaussians
    /// they were initialized from (track `k` ↔ Gaussian `k`, both in ascending Point3DId order)
    /// instead of separate parameters X_k. Each step the means are read back after the GPU Adam
    /// step, L_BA moves them on the CPU and they are written back, so the merged parameter
    /// follows both gradients. MCMC relocation may put another Gaussian into slot `k`; the
    /// track then follows that slot (its Huber loss bounds the pull of the jump).
    pub merge_tracks: bool,
    /// Scan the scene for non-finite parameters every this many steps (one download each; 0:
    /// only at checkpoints, which always scan). The renderer culls non-finite Gaussians, so a
    /// NaN parameter never shows up as a NaN gradient in Adam's flags; this scan finds it.
    pub finite_check_every: u32,
    /// The SH degree in use rises by one every this many steps up to the scene's (3DGS
    /// `oneupSHdegree` every 1000).
    pub sh_degree_interval: u32,
    /// Checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: u32,
    /// Log the loss every this many steps (each log costs nothing extra: it rides the step's
    /// sync).
    pub log_every: u32,
    /// `--eval-every`: evaluate the held-out views every this many steps (0: only at the end;
    /// one evaluation of a few views costs about as much as a few steps);
    /// the bar shows the last held-out PSNR and `metrics.json` the curve. Evaluation time is
    /// not training time (reported apart).
    pub eval_every: u32,
    /// `--bench`: wait for the GPU after the forward, the loss and the backward, so that
    /// [`PhaseTimes`](super::PhaseTimes) splits them (three more syncs per step; off for real runs).
    pub phase_syncs: bool,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            steps: 3000,
            seed: 0,
            render: RenderOptions::default(),
            loss: LossOptions::default(),
            adam: AdamOptions::default(),
            mcmc: McmcOptions::default(),
            joint_ba: JointBaOptions::default(),
            pose: PoseAdamOptions::default(),
            split: SplitOptions::default(),
            pre_bundle: PreBundleOptions::default(),
            mesh: MeshLoopOptions::default(),
            joint_ba_enabled: true,
            merge_tracks: false,
            finite_check_every: 100,
            sh_degree_interval: 1000,
            checkpoint_every: 1000,
            log_every: 10,
            phase_syncs: false,
            eval_every: 500,
        }
    }
}
