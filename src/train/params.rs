//! The table of parameter groups that Adam, MCMC, the GPU buffers, checkpoints and the readbacks
//! iterate (in the spirit of gsplat's `strategy/ops.py`, which walks a dict of named parameters):
//! a group is a name, a stride (f32 per Gaussian), a learning-rate rule and a relocation rule.
//! The five Gaussian groups come first, in the scene layout's order ([`GAUSSIAN_GROUPS`]); a run
//! may append more (the mesh phase's SDF per pivot: 9 per Gaussian), and adding one is one
//! [`ParamGroup`] value, not an edit of the optimizer, MCMC or the checkpoint code.

use super::adam::{LearningRates, LrSplit};
use crate::splat::gpu::layout::{
    SceneArrays, LOG_SCALE_STRIDE, MEAN_STRIDE, OPACITY_STRIDE, QUAT_STRIDE, SH_STRIDE,
};

/// How a group's learning rate follows the step (the rates themselves are in
/// [`LearningRates`], which the scene extent sets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LrRule {
    /// The means' exponential decay (`LearningRates::means`).
    Means,
    Scales,
    Rotations,
    Opacities,
    /// SH: the DC coefficients (the first 3 of each Gaussian's block) at `sh_dc`, the rest at
    /// `sh_rest` (3DGS `feature_lr` and `feature_lr / 20`).
    Sh,
    /// A constant rate, parameter units per step.
    Constant(f64),
}

impl LrRule {
    /// The rate at 1-based step `t`, with the second rate of part of the block if any.
    pub fn rate(self, lr: &LearningRates, t: u32, stride: usize) -> (f64, Option<LrSplit>) {
        match self {
            Self::Means => (lr.means_lr_at(t), None),
            Self::Scales => (lr.scales, None),
            Self::Rotations => (lr.rotations, None),
            Self::Opacities => (lr.opacities, None),
            Self::Sh => (
                lr.sh_dc,
                Some(LrSplit {
                    period: stride as u32,
                    head: 3,
                    tail_lr: lr.sh_rest,
                }),
            ),
            Self::Constant(rate) => (rate, None),
        }
    }
}

/// What MCMC relocation and growth give the copy of a Gaussian in this group.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Relocation {
    /// The source's values (3DGS-MCMC: a copy takes every parameter of its source; the MCMC
    /// rule then splits opacity and scale, which it reads by name).
    Copy,
    /// This value in every element (state that belongs to a place, not to a Gaussian, and is
    /// rebuilt where the copy lands).
    Reset(f32),
}

/// One parameter group: its name (also its checkpoint key and the name errors give), f32 per
/// Gaussian, learning-rate rule and relocation rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamGroup {
    pub name: &'static str,
    pub stride: usize,
    pub lr: LrRule,
    pub relocation: Relocation,
}

pub const MEANS: &str = "means";
pub const LOG_SCALES: &str = "log_scales";
pub const QUATS: &str = "quats";
pub const OPACITY_LOGITS: &str = "opacity_logits";
pub const SH: &str = "sh";

/// The Gaussians' groups, in the scene layout's (and Adam's) order.
pub const GAUSSIAN_GROUPS: [ParamGroup; 5] = [
    ParamGroup {
        name: MEANS,
        stride: MEAN_STRIDE,
        lr: LrRule::Means,
        relocation: Relocation::Copy,
    },
    ParamGroup {
        name: LOG_SCALES,
        stride: LOG_SCALE_STRIDE,
        lr: LrRule::Scales,
        relocation: Relocation::Copy,
    },
    ParamGroup {
        name: QUATS,
        stride: QUAT_STRIDE,
        lr: LrRule::Rotations,
        relocation: Relocation::Copy,
    },
    ParamGroup {
        name: OPACITY_LOGITS,
        stride: OPACITY_STRIDE,
        lr: LrRule::Opacities,
        relocation: Relocation::Copy,
    },
    ParamGroup {
        name: SH,
        stride: SH_STRIDE,
        lr: LrRule::Sh,
        relocation: Relocation::Copy,
    },
];

/// A group's array whose length is not `stride × N`.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{group}: {got} f32, expected {expected} for {num_gaussians} Gaussians")]
pub struct LengthError {
    pub group: &'static str,
    pub got: usize,
    pub expected: usize,
    pub num_gaussians: usize,
}

/// Every group's values (or Adam moments) on the CPU, in table order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamArrays {
    pub groups: Vec<ParamGroup>,
    pub values: Vec<Vec<f32>>,
}

impl ParamArrays {
    /// The five Gaussian groups of `scene`.
    pub fn from_scene(scene: SceneArrays) -> Self {
        Self {
            groups: GAUSSIAN_GROUPS.to_vec(),
            values: vec![
                scene.means,
                scene.log_scales,
                scene.quats,
                scene.opacity_logits,
                scene.sh,
            ],
        }
    }

    /// The five Gaussian groups as the renderer's arrays (empty where a group is missing).
    pub fn to_scene(&self) -> SceneArrays {
        let get = |name| self.get(name).cloned().unwrap_or_default();
        SceneArrays {
            means: get(MEANS),
            log_scales: get(LOG_SCALES),
            quats: get(QUATS),
            opacity_logits: get(OPACITY_LOGITS),
            sh: get(SH),
        }
    }

    /// All-zero arrays of the same groups and lengths (gradients, fresh moments).
    pub fn zeros_like(&self) -> Self {
        Self {
            groups: self.groups.clone(),
            values: self.values.iter().map(|v| vec![0.0; v.len()]).collect(),
        }
    }

    /// Appends `group` with `values`.
    pub fn push(&mut self, group: ParamGroup, values: Vec<f32>) {
        self.groups.push(group);
        self.values.push(values);
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.groups.iter().position(|g| g.name == name)
    }

    pub fn get(&self, name: &str) -> Option<&Vec<f32>> {
        self.index(name).map(|g| &self.values[g])
    }

    pub fn get_mut(&mut self, name: &str) -> Option<&mut Vec<f32>> {
        self.index(name).map(|g| &mut self.values[g])
    }

    /// The Gaussian count: the first group's length over its stride.
    pub fn num_gaussians(&self) -> usize {
        match (self.groups.first(), self.values.first()) {
            (Some(g), Some(v)) if g.stride > 0 => v.len() / g.stride,
            _ => 0,
        }
    }

    /// The Gaussian count, after checking that every group holds `stride × N` values.
    pub fn check(&self) -> Result<usize, LengthError> {
        let n = self.num_gaussians();
        for (group, values) in self.groups.iter().zip(&self.values) {
            if values.len() != n * group.stride {
                return Err(LengthError {
                    group: group.name,
                    got: values.len(),
                    expected: n * group.stride,
                    num_gaussians: n,
                });
            }
        }
        Ok(n)
    }

    /// Gaussian `to` becomes a copy of `from` under each group's relocation rule.
    pub fn copy_gaussian(&mut self, from: usize, to: usize) {
        for (group, values) in self.groups.iter().zip(&mut self.values) {
            let s = group.stride;
            match group.relocation {
                Relocation::Copy => values.copy_within(from * s..(from + 1) * s, to * s),
                Relocation::Reset(v) => values[to * s..(to + 1) * s].fill(v),
            }
        }
    }

    /// Appends a copy of Gaussian `from` under each group's relocation rule.
    pub fn push_copy(&mut self, from: usize) {
        for (group, values) in self.groups.iter().zip(&mut self.values) {
            let s = group.stride;
            match group.relocation {
                Relocation::Copy => values.extend_from_within(from * s..(from + 1) * s),
                Relocation::Reset(v) => values.extend(std::iter::repeat_n(v, s)),
            }
        }
    }

    /// Zeroes the rows of the Gaussians `rows` in every group and grows every group with zeros
    /// to `num_gaussians` (Adam moments after a refinement).
    pub fn zero_rows_and_grow(&mut self, rows: &[usize], num_gaussians: usize) {
        for (group, values) in self.groups.iter().zip(&mut self.values) {
            let s = group.stride;
            for &i in rows {
                if let Some(row) = values.get_mut(i * s..(i + 1) * s) {
                    row.fill(0.0);
                }
            }
            values.resize(num_gaussians * s, 0.0);
        }
    }
}
