//! The step's loss terms: an ordered list, each with a schedule, a stage and its outputs.
//!
//! A step runs the stages in this order, and in each stage the active terms in list order:
//! 1. [`TermStage::Image`]: after the forward, terms write image cotangents (RGB, alpha, depth,
//!    normal) into [`ImageCotangents`]; the renderer's backward turns them into Gaussian
//!    gradients (it overwrites the Gaussian gradient buffers).
//! 2. [`TermStage::Parameters`]: terms add gradients to parameter groups directly (the MCMC
//!    regularizers; a mesh term's SDF gradients). Groups the backward does not write start the
//!    step at zero.
//! 3. Adam on every group, then one sync that reads back what the terms asked for by name.
//! 4. [`TermStage::Host`]: CPU terms add gradients of the poses and track points (the joint BA).
//!
//! A new loss is a new [`Term`] pushed with [`super::Trainer::add_term`], not an edit of the step.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Vector3};

use super::groups::ParamBuffers;
use super::TrainingError;
use crate::gpu::GpuContext;
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::gpu::raster::CotangentBuffers;
use crate::train::joint_ba::TrackObservations;

/// Steps `t` (1-based) with `start ≤ t < stop` and `(t − start) % every == 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schedule {
    pub start: u32,
    pub stop: u32,
    pub every: u32,
}

impl Schedule {
    pub const ALWAYS: Self = Self {
        start: 1,
        stop: u32::MAX,
        every: 1,
    };

    pub fn is_active(&self, t: u32) -> bool {
        t >= self.start && t < self.stop && (t - self.start) % self.every.max(1) == 0
    }
}

/// When in a step a term runs (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum TermStage {
    Image,
    Parameters,
    Host,
}

/// Cotangents of the rendered images for the backward: `rgba` per view size (written, not
/// accumulated, by the photometric term), `depth` and `normal` shared by every size (sized for
/// the largest view); a term that writes depth or normal cotangents declares it with
/// [`Term::writes_depth_normal`], and the step then clears them before the image stage.
pub struct ImageCotangents {
    pub rgba: Vec<((usize, usize), wgpu::Buffer)>,
    pub depth: wgpu::Buffer,
    pub normal: wgpu::Buffer,
}

impl ImageCotangents {
    /// The cotangent buffers for a view of `size` pixels.
    pub fn for_size(&self, size: (usize, usize)) -> Result<CotangentBuffers<'_>, TrainingError> {
        let rgba = self
            .rgba
            .iter()
            .find(|(s, _)| *s == size)
            .map(|(_, b)| b)
            .ok_or(TrainingError::NoKernelForSize(size.0, size.1))?;
        Ok(CotangentBuffers {
            rgba,
            depth: &self.depth,
            normal: &self.normal,
        })
    }
}

/// What the GPU stages of a term read.
#[derive(Clone, Copy)]
pub struct GpuInputs<'a> {
    pub ctx: &'a GpuContext,
    /// The stage being encoded (a term may run in more than one, [`Term::runs_in`]).
    pub stage: TermStage,
    /// 1-based step.
    pub step: u32,
    pub view: usize,
    pub camera: &'a Pinhole,
    /// Every view's pose (the step's view is `cam_from_world[view]`).
    pub cam_from_world: &'a [Isometry3<f64>],
    /// The scene's SH degree and the run's render options (for terms that render).
    pub scene_sh_degree: usize,
    pub render: &'a RenderOptions,
    /// The forward's images (RGBA, depth, normal).
    pub rendered: CotangentBuffers<'a>,
    /// The view's photo (RGBA f32).
    pub target: &'a wgpu::Buffer,
    pub cotangents: CotangentBuffers<'a>,
    pub params: &'a ParamBuffers,
    /// True on steps whose loss values are logged (read back in the step's one sync).
    pub log: bool,
}

/// What the host stage of a term reads.
pub struct HostInputs<'a> {
    pub step: u32,
    pub view: usize,
    pub tracks: &'a TrackObservations,
    pub cam_from_world: &'a [Isometry3<f64>],
    pub points_world: &'a [Vector3<f64>],
}

/// Gradients of the CPU parameters (poses and track points) that host terms add to.
pub struct HostGrads {
    /// ∂L/∂ξ per pose (left se(3) increment), one per view.
    pub cam_from_world: Vec<[f64; 6]>,
    /// ∂L/∂X per track point, `None` until a term writes one (then the points step).
    pub points_world: Option<Vec<Vector3<f64>>>,
}

/// GPU buffers to read back in the step's sync, by name.
#[derive(Default)]
pub struct Readbacks<'a> {
    entries: Vec<(String, &'a wgpu::Buffer, u64)>,
}

impl<'a> Readbacks<'a> {
    /// Reads `len` 32-bit words of `buffer` as `name`.
    pub fn push(&mut self, name: impl Into<String>, buffer: &'a wgpu::Buffer, len: u64) {
        self.entries.push((name.into(), buffer, len));
    }

    /// Submits `encoder` and reads every entry (one sync).
    pub fn submit(
        self,
        ctx: &GpuContext,
        encoder: wgpu::CommandEncoder,
    ) -> Result<ReadResults, TrainingError> {
        let reads: Vec<(&wgpu::Buffer, u64)> =
            self.entries.iter().map(|(_, b, len)| (*b, *len)).collect();
        let raw = ctx.submit_and_read::<u32>(encoder, &reads)?;
        Ok(ReadResults(
            self.entries
                .into_iter()
                .map(|(name, _, _)| name)
                .zip(raw)
                .collect(),
        ))
    }
}

/// The words read back, by name.
pub struct ReadResults(BTreeMap<String, Vec<u32>>);

impl ReadResults {
    pub fn words(&self, name: &str) -> Option<&[u32]> {
        self.0.get(name).map(Vec::as_slice)
    }

    pub fn take(&mut self, name: &str) -> Option<Vec<u32>> {
        self.0.remove(name)
    }

    /// The first word of `name` as an f32 (a loss value).
    pub fn scalar(&self, name: &str) -> Option<f32> {
        self.words(name)?.first().map(|&b| f32::from_bits(b))
    }
}

/// One loss term of the step (module docs).
pub trait Term {
    /// Its name in logs, the `--bench` table and readbacks.
    fn name(&self) -> &'static str;

    /// Its first stage (terms are ordered by it).
    fn stage(&self) -> TermStage;

    /// Whether it runs in `stage`: its own by default. A term that writes image cotangents
    /// and also adds parameter gradients computed with them (the mesh phase: the splats'
    /// depth cotangent, then the pivots' gradients after the backward) runs in both.
    fn runs_in(&self, stage: TermStage) -> bool {
        stage == self.stage()
    }

    fn schedule(&self) -> Schedule {
        Schedule::ALWAYS
    }

    /// Whether its GPU stage adds to the depth or normal cotangents.
    fn writes_depth_normal(&self) -> bool {
        false
    }

    /// The GPU stages (`inputs.stage`): encode its work; register its value's readback under
    /// [`Self::name`] on logged steps.
    fn encode<'a>(
        &'a self,
        _inputs: &GpuInputs<'a>,
        _encoder: &mut wgpu::CommandEncoder,
        _reads: &mut Readbacks<'a>,
    ) -> Result<(), TrainingError> {
        Ok(())
    }

    /// The host stage: add to `grads`; returns the term's value if it has one.
    fn host(
        &self,
        _inputs: &HostInputs<'_>,
        _grads: &mut HostGrads,
    ) -> Result<Option<f64>, TrainingError> {
        Ok(None)
    }

    /// What it measured over the run (counts, timings, last values), for `metrics.json` and
    /// the `--bench` table; `None` for terms with nothing beyond their time.
    fn report(&self) -> Option<serde_json::Value> {
        None
    }
}

/// Seconds spent in one term, summed over the steps (GPU terms: only with phase syncs).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TermTime {
    pub name: String,
    pub seconds: f64,
}

/// Adds `seconds` to the entry of `name`.
pub fn add_term_time(times: &mut Vec<TermTime>, name: &str, seconds: f64) {
    match times.iter_mut().find(|t| t.name == name) {
        Some(t) => t.seconds += seconds,
        None => times.push(TermTime {
            name: name.to_string(),
            seconds,
        }),
    }
}
