//! The scene's parameter groups (means, log-scales, quaternions, opacity logits, SH) as the
//! optimizer sees them: names, strides, buffers, and one Adam state each.

use super::super::adam::AdamState;
use crate::gpu::GpuContext;
use crate::splat::gpu::layout::{SceneArrays, SceneBuffers, SH_STRIDE};

/// The parameter groups in the scene layout, in Adam order.
pub(super) const GROUPS: [&str; 5] = ["means", "log_scales", "quats", "opacity_logits", "sh"];

pub(super) fn group_buffer(scene: &SceneBuffers, group: usize) -> &wgpu::Buffer {
    match group {
        0 => &scene.means,
        1 => &scene.log_scales,
        2 => &scene.quats,
        3 => &scene.opacity_logits,
        _ => &scene.sh,
    }
}

pub(super) fn group_values(arrays: &mut SceneArrays, group: usize) -> &mut Vec<f32> {
    match group {
        0 => &mut arrays.means,
        1 => &mut arrays.log_scales,
        2 => &mut arrays.quats,
        3 => &mut arrays.opacity_logits,
        _ => &mut arrays.sh,
    }
}

/// Floats per Gaussian in each group.
pub(super) const GROUP_STRIDES: [usize; 5] = [3, 3, 4, 1, SH_STRIDE];

/// One Adam state per group for `n` Gaussians, with the given moments if any.
pub(super) fn adam_states(
    ctx: &GpuContext,
    n: usize,
    moments: Option<(&SceneArrays, &SceneArrays)>,
) -> Vec<AdamState> {
    (0..GROUPS.len())
        .map(|g| {
            let state = AdamState::new(ctx, (n * GROUP_STRIDES[g]) as u32);
            if let Some((m, v)) = moments {
                let (mut m, mut v) = (m.clone(), v.clone());
                let (mv, vv) = (group_values(&mut m, g), group_values(&mut v, g));
                if !mv.is_empty() {
                    ctx.queue()
                        .write_buffer(state.exp_avg(), 0, bytemuck::cast_slice(mv));
                    ctx.queue()
                        .write_buffer(state.exp_avg_sq(), 0, bytemuck::cast_slice(vv));
                }
            }
            state
        })
        .collect()
}
