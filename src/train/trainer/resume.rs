//! Checkpoints of a [`Trainer`]: capture, atomic save, validated resume. A checkpoint keeps
//! every option of the run; a resume refuses any changed one by name, except those that do not
//! shape the trajectory ([`RESUMABLE`]).

use std::path::Path;
use std::time::Instant;

use serde_json::{Map, Value};

use super::super::checkpoint::VecAdamState;
use super::super::checkpoint::{self, Checkpoint, CheckpointErrorKind, GroupState, RngState};
use super::super::params::ParamArrays;
use super::groups::ParamBuffers;
use super::{Trainer, TrainingError};

/// Options a resumed run may change: the step count (a run of N/2 steps resumes to N) and the
/// intervals of checkpoints, logs, evaluations and finite scans, and the phase syncs; none
/// changes what a step computes.
pub const RESUMABLE: [&str; 6] = [
    "train.steps",
    "train.checkpoint_every",
    "train.log_every",
    "train.eval_every",
    "train.finite_check_every",
    "train.phase_syncs",
];

/// `value` flattened to `dotted.path → JSON text` leaves.
fn flatten(prefix: &str, value: &Value, out: &mut Vec<(String, String)>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&path, v, out);
            }
        }
        leaf => out.push((prefix.to_string(), leaf.to_string())),
    }
}

/// The first option (by path) that differs between `found` (a checkpoint's) and `expected`
/// (this run's), outside [`RESUMABLE`].
pub fn changed_option(found: &Value, expected: &Value) -> Option<CheckpointErrorKind> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    flatten("", found, &mut a);
    flatten("", expected, &mut b);
    let missing = || "(absent)".to_string();
    let mut paths: Vec<&String> = a.iter().chain(&b).map(|(p, _)| p).collect();
    paths.sort();
    paths.dedup();
    for path in paths {
        if RESUMABLE.contains(&path.as_str()) {
            continue;
        }
        let value = |list: &[(String, String)]| {
            list.iter().find(|(p, _)| p == path).map(|(_, v)| v.clone())
        };
        let (f, e) = (value(&a), value(&b));
        if f != e {
            return Some(CheckpointErrorKind::OptionChanged {
                option: path.clone(),
                found: f.unwrap_or_else(missing),
                expected: e.unwrap_or_else(missing),
            });
        }
    }
    None
}

impl Trainer<'_> {
    /// Every option of the run as JSON: the trainer's under `train` (the layout of
    /// [`crate::train::config::TrainConfig`]) and those recorded by the caller.
    pub fn recorded_options(&self) -> Value {
        let mut map = Map::new();
        let train = serde_json::to_value(&self.options).unwrap_or(Value::Null);
        map.insert("train".to_string(), train);
        for (k, v) in &self.recorded {
            map.insert(k.clone(), v.clone());
        }
        Value::Object(map)
    }

    /// Everything needed to resume.
    pub fn checkpoint(&self) -> Result<Checkpoint, TrainingError> {
        let params = self.state.params.download(self.ctx)?;
        self.check_finite(&params)?;
        let (m, v) = self.state.params.download_moments(self.ctx)?;
        let groups = params
            .groups
            .iter()
            .enumerate()
            .map(|(g, group)| GroupState {
                name: group.name.to_string(),
                stride: group.stride,
                values: params.values[g].clone(),
                m: m.values[g].clone(),
                v: v.values[g].clone(),
            })
            .collect();
        Ok(Checkpoint {
            step: u64::from(self.state.step),
            options: self.recorded_options(),
            sh_degree: self.state.sh_degree as u32,
            groups,
            groups_adam_step: u64::from(self.state.step),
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

    /// This run's groups with the checkpoint's values and moments, if the names and strides
    /// agree with this run's table.
    fn restored_groups(&self, ckpt: &Checkpoint) -> Result<[ParamArrays; 3], CheckpointErrorKind> {
        let table = &self.state.params.groups;
        let same = table.len() == ckpt.groups.len()
            && table
                .iter()
                .zip(&ckpt.groups)
                .all(|(a, b)| a.name == b.name && a.stride == b.stride);
        if !same {
            let list = |it: Vec<String>| it.join(", ");
            return Err(CheckpointErrorKind::GroupsDiffer {
                found: list(
                    ckpt.groups
                        .iter()
                        .map(|g| format!("{}×{}", g.name, g.stride))
                        .collect(),
                ),
                expected: list(
                    table
                        .iter()
                        .map(|g| format!("{}×{}", g.name, g.stride))
                        .collect(),
                ),
            });
        }
        let part = |f: fn(&GroupState) -> &Vec<f32>| ParamArrays {
            groups: table.clone(),
            values: ckpt.groups.iter().map(|g| f(g).clone()).collect(),
        };
        Ok([part(|g| &g.values), part(|g| &g.m), part(|g| &g.v)])
    }

    /// Restores the state saved in `path` (made by a run with the same options and views).
    pub fn resume_from(&mut self, path: &Path) -> Result<(), TrainingError> {
        let ckpt = checkpoint::load(path)?;
        let resume_err = |kind| TrainingError::Resume {
            path: path.to_path_buf(),
            kind,
        };
        if let Some(changed) = changed_option(&ckpt.options, &self.recorded_options()) {
            return Err(resume_err(changed));
        }
        let ids: Vec<_> = self.views.iter().map(|v| v.image_id).collect();
        if ckpt.image_ids != ids || ckpt.point_ids != self.tracks.point_ids {
            return Err(resume_err(CheckpointErrorKind::Inconsistent(
                "images or track points differ from this run's model".to_string(),
            )));
        }
        let [values, m, v] = self.restored_groups(&ckpt).map_err(resume_err)?;
        self.state.step = ckpt.step as u32;
        self.state.sh_degree = ckpt.sh_degree as usize;
        self.state.params = ParamBuffers::upload(self.ctx, &values, Some((&m, &v)))?;
        self.state.cam_from_world = ckpt.cam_from_world;
        self.state.pose_adam.adam = ckpt.pose_adam.restore(self.state.pose_adam.options.adam);
        self.state.pose_adam.frozen = ckpt.pose_frozen;
        self.state.points_world = ckpt.points_world;
        self.state.point_adam.adam = ckpt.point_adam.restore(self.state.point_adam.adam.params);
        self.state.rng = ckpt.rng.restore();
        Ok(())
    }
}
