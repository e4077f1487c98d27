//! The parameter table on the GPU ([`ParamBuffers`]): per group a value buffer, a gradient
//! buffer and an Adam state, in table order. The renderer sees the five Gaussian groups as
//! [`SceneBuffers`] holding the same buffers (wgpu buffers are shared handles).

use super::super::adam::AdamState;
use super::super::params::{ParamArrays, ParamGroup, LOG_SCALES, MEANS, OPACITY_LOGITS, QUATS, SH};
use super::TrainingError;
use crate::gpu::GpuContext;
use crate::splat::gpu::layout::SceneBuffers;

/// Every group's buffers for `num_gaussians` Gaussians.
pub struct ParamBuffers {
    pub groups: Vec<ParamGroup>,
    pub num_gaussians: usize,
    pub values: Vec<wgpu::Buffer>,
    pub grads: Vec<wgpu::Buffer>,
    pub adam: Vec<AdamState>,
    /// The Gaussian groups of `values` and `grads`, as the renderer binds them.
    pub scene: SceneBuffers,
    pub scene_grads: SceneBuffers,
}

/// A buffer of `values`, at least 4 bytes so that an empty group still binds.
fn upload_values(ctx: &GpuContext, label: &str, values: &[f32]) -> wgpu::Buffer {
    let padded: &[f32] = if values.is_empty() { &[0.0] } else { values };
    ctx.storage_buffer_from_slice(label, padded, wgpu::BufferUsages::empty())
}

fn scene_view(
    groups: &[ParamGroup],
    buffers: &[wgpu::Buffer],
    n: usize,
) -> Result<SceneBuffers, TrainingError> {
    let find = |name: &'static str| {
        groups
            .iter()
            .position(|g| g.name == name)
            .map(|g| buffers[g].clone())
            .ok_or(TrainingError::MissingGroup(name))
    };
    Ok(SceneBuffers {
        num_gaussians: n,
        means: find(MEANS)?,
        log_scales: find(LOG_SCALES)?,
        quats: find(QUATS)?,
        opacity_logits: find(OPACITY_LOGITS)?,
        sh: find(SH)?,
    })
}

impl ParamBuffers {
    /// Uploads `arrays` with zero gradients and the given Adam moments (zero when `None`).
    pub fn upload(
        ctx: &GpuContext,
        arrays: &ParamArrays,
        moments: Option<(&ParamArrays, &ParamArrays)>,
    ) -> Result<Self, TrainingError> {
        let n = arrays.check()?;
        let groups = arrays.groups.clone();
        let values: Vec<wgpu::Buffer> = groups
            .iter()
            .zip(&arrays.values)
            .map(|(g, v)| upload_values(ctx, &format!("train scene.{}", g.name), v))
            .collect();
        let grads: Vec<wgpu::Buffer> = groups
            .iter()
            .map(|g| {
                upload_values(
                    ctx,
                    &format!("train grads.{}", g.name),
                    &vec![0.0; n * g.stride],
                )
            })
            .collect();
        let adam = (0..groups.len())
            .map(|g| {
                let state = AdamState::new(ctx, (n * groups[g].stride) as u32);
                if let Some((m, v)) = moments {
                    if !m.values[g].is_empty() {
                        ctx.queue().write_buffer(
                            state.exp_avg(),
                            0,
                            bytemuck::cast_slice(&m.values[g]),
                        );
                        ctx.queue().write_buffer(
                            state.exp_avg_sq(),
                            0,
                            bytemuck::cast_slice(&v.values[g]),
                        );
                    }
                }
                state
            })
            .collect();
        Ok(Self {
            scene: scene_view(&groups, &values, n)?,
            scene_grads: scene_view(&groups, &grads, n)?,
            groups,
            num_gaussians: n,
            values,
            grads,
            adam,
        })
    }

    /// Element count of group `g`.
    pub fn len(&self, g: usize) -> u64 {
        (self.num_gaussians * self.groups[g].stride) as u64
    }

    fn arrays(&self, raw: Vec<Vec<f32>>) -> ParamArrays {
        ParamArrays {
            groups: self.groups.clone(),
            values: raw,
        }
    }

    /// Every group's values (one sync).
    pub fn download(&self, ctx: &GpuContext) -> Result<ParamArrays, TrainingError> {
        let reads: Vec<(&wgpu::Buffer, u64)> = self
            .values
            .iter()
            .enumerate()
            .map(|(g, b)| (b, self.len(g)))
            .collect();
        let raw = ctx.submit_and_read::<f32>(ctx.encoder("train scene download"), &reads)?;
        Ok(self.arrays(raw))
    }

    /// Every group's Adam first and second moments (one sync).
    pub fn download_moments(
        &self,
        ctx: &GpuContext,
    ) -> Result<(ParamArrays, ParamArrays), TrainingError> {
        let mut reads = Vec::new();
        for state in &self.adam {
            reads.push((state.exp_avg(), u64::from(state.len())));
            reads.push((state.exp_avg_sq(), u64::from(state.len())));
        }
        let raw = ctx.submit_and_read::<f32>(ctx.encoder("moments download"), &reads)?;
        let (mut m, mut v) = (Vec::new(), Vec::new());
        for (k, values) in raw.into_iter().enumerate() {
            if k % 2 == 0 {
                m.push(values);
            } else {
                v.push(values);
            }
        }
        Ok((self.arrays(m), self.arrays(v)))
    }
}
