//! Checkpoints of a [`Trainer`]: capture, atomic save, validated resume.

use std::path::Path;
use std::time::Instant;

use super::super::checkpoint::{self, Checkpoint, RngState, SceneAdamState, VecAdamState};
use super::groups::adam_states;
use super::{TrainOptions, Trainer, TrainingError};
use crate::splat::gpu::layout::SceneBuffers;

impl Trainer<'_> {
    /// Hash of the options that shape the trajectory: the step count, checkpoint, log,
    /// evaluation and finite-check intervals and the phase syncs are left out, so a run of N/2
    /// steps resumes to N.
    fn options_hash(&self) -> u64 {
        let defaults = TrainOptions::default();
        let trajectory = TrainOptions {
            steps: defaults.steps,
            checkpoint_every: defaults.checkpoint_every,
            log_every: defaults.log_every,
            finite_check_every: defaults.finite_check_every,
            eval_every: defaults.eval_every,
            phase_syncs: defaults.phase_syncs,
            ..self.options.clone()
        };
        let canonical = serde_json::to_vec(&trajectory).unwrap_or_default();
        checkpoint::options_hash(&canonical)
    }

    /// Everything needed to resume.
    pub fn checkpoint(&self) -> Result<Checkpoint, TrainingError> {
        let (scene, m, v) = self.download_scene_and_moments()?;
        self.check_finite(&scene)?;
        Ok(Checkpoint {
            step: u64::from(self.state.step),
            options_hash: self.options_hash(),
            sh_degree: self.state.sh_degree as u32,
            scene,
            scene_adam: SceneAdamState {
                step: u64::from(self.state.step),
                m,
                v,
            },
            image_ids: self.views.iter().map(|v| v.image_id).collect(),
            cam_from_world: self.state.cam_from_world.clone(),
            pose_adam: VecAdamState::capture(&self.state.pose_adam.adam),
            pose_frozen: self.state.pose_adam.frozen.clone(),
            point_ids: self.tracks.point_ids.clone(),
            points_world: self.state.points_world.clone(),
            point_adam: VecAdamState::capture(&self.state.point_adam.adam),
            rng: RngState::capture(&self.state.rng),
        })
    }

    /// Writes a checkpoint atomically.
    pub fn save_checkpoint(&mut self, path: &Path) -> Result<(), TrainingError> {
        let start = Instant::now();
        checkpoint::save(path, &self.checkpoint()?)?;
        self.times.checkpoints += start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Restores the state saved in `path` (made by a run with the same options and views).
    pub fn resume_from(&mut self, path: &Path) -> Result<(), TrainingError> {
        let ckpt = checkpoint::load(path)?;
        let resume_err = |kind| TrainingError::Resume {
            path: path.to_path_buf(),
            kind,
        };
        ckpt.check_options(self.options_hash())
            .map_err(resume_err)?;
        let ids: Vec<_> = self.views.iter().map(|v| v.image_id).collect();
        if ckpt.image_ids != ids || ckpt.point_ids != self.tracks.point_ids {
            return Err(resume_err(checkpoint::CheckpointErrorKind::Inconsistent(
                "images or track points differ from this run's model".to_string(),
            )));
        }
        let ctx = self.ctx;
        let n = ckpt.scene.opacity_logits.len();
        self.state.step = ckpt.step as u32;
        self.state.sh_degree = ckpt.sh_degree as usize;
        self.state.scene = SceneBuffers::upload(ctx, "train scene", &ckpt.scene);
        self.state.grads = SceneBuffers::zeroed(ctx, "train grads", n);
        self.state.adam = adam_states(ctx, n, Some((&ckpt.scene_adam.m, &ckpt.scene_adam.v)));
        self.state.cam_from_world = ckpt.cam_from_world;
        self.state.pose_adam.adam = ckpt.pose_adam.restore(self.state.pose_adam.options.adam);
        self.state.pose_adam.frozen = ckpt.pose_frozen;
        self.state.points_world = ckpt.points_world;
        self.state.point_adam.adam = ckpt.point_adam.restore(self.state.point_adam.adam.params);
        self.state.rng = ckpt.rng.restore();
        Ok(())
    }
}
