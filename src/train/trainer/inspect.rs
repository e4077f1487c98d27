//! Looking at a [`Trainer`]'s state: the held-out evaluation, the scene, the finite scan, and
//! the test hooks (fault injection, bit fingerprints).

use serde::Serialize;

use super::super::loss::{psnr, ssim};
use super::super::params::ParamArrays;
use super::{Trainer, TrainingError};
use crate::splat::gaussians::Gaussians;

/// Evaluation of the held-out views.
#[derive(Clone, Debug, Default, Serialize)]
pub struct HeldOutMetrics {
    pub views: Vec<String>,
    pub psnr: Vec<f64>,
    pub ssim: Vec<f64>,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
}

/// FNV-1a over 64-bit words.
fn fnv(words: impl Iterator<Item = u64>) -> u64 {
    words.fold(0xcbf2_9ce4_8422_2325_u64, |h, w| {
        (h ^ w).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Trainer<'_> {
    /// The first non-finite parameter, as an error naming the step and the group.
    pub(super) fn check_finite(&self, params: &ParamArrays) -> Result<(), TrainingError> {
        for (group, values) in params.groups.iter().zip(&params.values) {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(TrainingError::NonFiniteParameter {
                    step: self.state.step,
                    group: group.name,
                    index: index as u32,
                    gaussian: (index / group.stride) as u32,
                });
            }
        }
        Ok(())
    }

    /// Test hook (fault injection): sets element `index` of parameter group `group` on the GPU.
    #[doc(hidden)]
    pub fn set_parameter(&mut self, group: &str, index: usize, value: f32) -> bool {
        let params = &self.state.params;
        let Some(g) = params.groups.iter().position(|gr| gr.name == group) else {
            return false;
        };
        if index as u64 >= params.len(g) {
            return false;
        }
        self.ctx.queue().write_buffer(
            &params.values[g],
            (index * 4) as u64,
            bytemuck::bytes_of(&value),
        );
        true
    }

    /// Every group's values (one sync).
    pub fn parameters(&self) -> Result<ParamArrays, TrainingError> {
        self.state.params.download(self.ctx)
    }

    /// PSNR and SSIM of the held-out views at their current poses.
    pub fn evaluate_held_out(&mut self) -> Result<HeldOutMetrics, TrainingError> {
        let mut out = HeldOutMetrics::default();
        let mut render = self.options.render.clone();
        render.max_sh_degree = self.state.sh_degree;
        for &i in &self.split.test.clone() {
            let v = &self.views[i];
            self.renderer.forward(
                self.ctx,
                &self.state.params.scene,
                self.state.sh_degree,
                &self.state.cam_from_world[i],
                &v.camera,
                &render,
            )?;
            let images = self.renderer.read_images(self.ctx)?;
            let rendered: Vec<[f64; 3]> = images
                .rgba
                .iter()
                .map(|c| [0, 1, 2].map(|k| (c[k] as f64).clamp(0.0, 1.0)))
                .collect();
            let target: Vec<[f64; 3]> = v
                .target
                .iter()
                .map(|c| [c[0] as f64, c[1] as f64, c[2] as f64])
                .collect();
            let (w, h) = (v.camera.width, v.camera.height);
            out.views.push(v.name.clone());
            out.psnr.push(psnr(&rendered, &target, w, h)?);
            out.ssim.push(ssim(&rendered, &target, w, h)?);
        }
        let n = out.psnr.len().max(1) as f64;
        out.mean_psnr = out.psnr.iter().sum::<f64>() / n;
        out.mean_ssim = out.ssim.iter().sum::<f64>() / n;
        Ok(out)
    }

    /// The scene as it stands (one sync).
    pub fn gaussians(&self) -> Result<Gaussians, TrainingError> {
        Ok(self
            .state
            .params
            .scene
            .download(self.ctx)?
            .to_gaussians(self.state.sh_degree))
    }

    /// The values of group `name`, `None` when the table has no such group (one sync).
    pub fn group_values(&self, name: &str) -> Result<Option<Vec<f32>>, TrainingError> {
        let params = &self.state.params;
        let Some(g) = params.groups.iter().position(|g| g.name == name) else {
            return Ok(None);
        };
        let mut raw = self.ctx.submit_and_read::<f32>(
            self.ctx.encoder("group download"),
            &[(&params.values[g], params.len(g))],
        )?;
        Ok(raw.pop())
    }

    /// What each term with a report measured over the run, by term name.
    pub fn term_reports(&self) -> std::collections::BTreeMap<String, serde_json::Value> {
        self.terms
            .iter()
            .filter_map(|t| t.report().map(|r| (t.name().to_string(), r)))
            .collect()
    }

    /// Test hook (refactor guard): FNV-1a hashes of the last rendered RGBA image and of each
    /// Gaussian gradient buffer (means, log-scales, quats, opacity logits, SH), of the poses
    /// and of the track points, bit for bit (one sync).
    #[doc(hidden)]
    pub fn fingerprint(&self) -> Result<Vec<u64>, TrainingError> {
        let params = &self.state.params;
        let images = self.renderer.images();
        let mut reads: Vec<(&wgpu::Buffer, u64)> = vec![(images.rgba, images.rgba.size() / 4)];
        for g in 0..super::GAUSSIAN_GROUPS.len() {
            reads.push((&params.grads[g], params.len(g)));
        }
        let raw = self
            .ctx
            .submit_and_read::<u32>(self.ctx.encoder("fingerprint"), &reads)?;
        let mut out: Vec<u64> = raw
            .iter()
            .map(|words| fnv(words.iter().map(|&w| u64::from(w))))
            .collect();
        out.push(fnv(self.state.cam_from_world.iter().flat_map(|p| {
            let (q, t) = (p.rotation.coords, p.translation.vector);
            [q[0], q[1], q[2], q[3], t[0], t[1], t[2]].map(f64::to_bits)
        })));
        out.push(fnv(self
            .state
            .points_world
            .iter()
            .flat_map(|x| [x[0], x[1], x[2]].map(f64::to_bits))));
        Ok(out)
    }
}
