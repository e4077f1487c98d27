//! 3DGS-MCMC densification (Kheradmand et al. 2024) with gsplat's `MCMCStrategy` defaults, as
//! SPEC §4 states it, on the flat f32 scene arrays ([`SceneArrays`]) that the GPU buffers mirror.
//!
//! # Refinement (every `refine_every` steps, `refine_start < step < refine_stop`)
//! 1. **Relocation.** Gaussians with opacity `o < min_opacity` (dead; also any whose opacity
//!    logit is not finite) are moved onto live ones sampled with replacement ∝ opacity. A source
//!    sampled `c` times ends up as `n = c + 1` identical Gaussians (itself and its copies), each
//!    with `o' = 1 − (1 − o)^(1/n)` and scales `s' = s · o / D(o', n)`,
//!    `D = Σ_{i=1..n} Σ_{k=0..i−1} C(i−1, k) (−1)^k o'^(k+1) / √(k+1)` (the MCMC paper's
//!    binomial correction; `n` capped at `max_ratio` = gsplat's 51-entry binomial table), `o'`
//!    then clamped to `[min_opacity, 1 − ε_f32]`. The copies take every parameter of their
//!    source (after its update): same mean, rotation, SH.
//!    Why this `D`: the `n` coincident copies composite to `1 − (1 − o'g)^n`; expanding it and
//!    integrating each power `g^(k+1)` of a 1D Gaussian of width `s'` gives `s'√(2π)·D`, and
//!    matching the original's `o·s√(2π)` gives `s'`. The test checks exactly this integral.
//!    SPEC calls dead `o < 0.005`; gsplat writes `≤` (they differ on a set of measure zero).
//! 2. **Growth.** `n_new = min(cap_max, ⌊(1 + grow_rate)·N⌋) − N` new Gaussians (grow_rate 5%,
//!    cap 1M), sampled ∝ opacity among all, with the same split of opacity and scale between
//!    source and copy; the copies are appended.
//!
//! # Every step (after the optimizer step)
//! **Position noise**: `μ ← μ + lr_means · noise_lr · σ(−k(o − t)) · Σ·ε`, `ε ~ N(0, I)`,
//! `Σ = R diag(s²) Rᵀ`, k = 100, t = 0.005, noise_lr = 5e5 (SPEC §4; gsplat writes the gate as
//! `sigmoid(100·((1 − o) − 0.995))`, the same function).
//!
//! # Regularizers (added to the loss and, here, to the gradient arrays)
//! `λ_o · mean_i o_i + λ_Σ · mean_{i,a} s_ia`, λ_o = λ_Σ = 0.01 (the MCMC paper's values, and the
//! mean as both its code and gsplat's `simple_trainer` write it).
//!
//! # Optimizer state
//! [`RefineReport::moments_to_reset`] lists the Gaussians whose Adam moments must be zeroed:
//! relocation sources (their opacity and scale jumped; both reference codes reset them) and
//! targets (their moments belonged to a dead Gaussian). Growth sources keep theirs, as in gsplat;
//! appended Gaussians start at zero ([`reset_moments`] grows the moment arrays).

use std::ops::Range;

use nalgebra::{Matrix3, Vector3};
use rand::Rng;

use super::mcmc_gpu::{normal_sample, NoiseDraw};
use super::params::{LengthError, ParamArrays, LOG_SCALES, OPACITY_LOGITS};
use crate::splat::gaussians::{normalize_quat, quat_to_rotation};
use crate::splat::gpu::layout::{
    SceneArrays, LOG_SCALE_STRIDE, MEAN_STRIDE, OPACITY_STRIDE, QUAT_STRIDE, SH_STRIDE,
};

/// Options of MCMC densification (gsplat `MCMCStrategy` and `simple_trainer` MCMC defaults).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct McmcOptions {
    /// Largest number of Gaussians (`--max-gaussians`). SPEC §4 and gsplat say 1,000,000;
    /// 300,000 is what a 2-core machine with lavapipe trains in minutes and holds in memory.
    pub cap_max: usize,
    /// Refinement happens at steps `refine_start < step < refine_stop` that are multiples of
    /// `refine_every` (gsplat 500, 25,000, 100; strict inequalities as in gsplat).
    pub refine_start: u64,
    pub refine_stop: u64,
    pub refine_every: u64,
    /// Opacity below which a Gaussian is dead; also the floor of a relocated opacity (0.005).
    pub min_opacity: f64,
    /// Fractional growth per refinement (5%).
    pub grow_rate: f64,
    /// Position-noise multiplier of the means' learning rate (gsplat `noise_lr` 5e5).
    pub noise_lr: f64,
    /// Sharpness `k` of the noise gate `σ(−k(o − t))` (100).
    pub noise_gate_sharpness: f64,
    /// Gate threshold `t` (0.005).
    pub noise_gate_opacity: f64,
    /// λ_o (0.01).
    pub opacity_reg: f64,
    /// λ_Σ (0.01).
    pub scale_reg: f64,
    /// Largest copy count `n` in the relocation formula (gsplat's binomial table, 51).
    pub max_ratio: usize,
}

impl Default for McmcOptions {
    fn default() -> Self {
        Self {
            cap_max: 300_000,
            refine_start: 500,
            refine_stop: 25_000,
            refine_every: 100,
            min_opacity: 0.005,
            grow_rate: 0.05,
            noise_lr: 5e5,
            noise_gate_sharpness: 100.0,
            noise_gate_opacity: 0.005,
            opacity_reg: 0.01,
            scale_reg: 0.01,
            max_ratio: 51,
        }
    }
}

/// Scene arrays whose lengths disagree, or a parameter table without a group MCMC reads.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum McmcError {
    #[error(transparent)]
    GroupLength(#[from] LengthError),
    #[error("the parameter table has no {0} group, which MCMC reads")]
    MissingGroup(&'static str),
    #[error("{what}: {got} f32, expected {expected} for {num_gaussians} Gaussians")]
    Length {
        what: &'static str,
        got: usize,
        expected: usize,
        num_gaussians: usize,
    },
}

/// Number of Gaussians after checking that every array has the layout's length.
pub fn check_scene(scene: &SceneArrays) -> Result<usize, McmcError> {
    let n = scene.opacity_logits.len() / OPACITY_STRIDE;
    for (what, got, stride) in [
        ("means", scene.means.len(), MEAN_STRIDE),
        ("log_scales", scene.log_scales.len(), LOG_SCALE_STRIDE),
        ("quats", scene.quats.len(), QUAT_STRIDE),
        ("opacity_logits", scene.opacity_logits.len(), OPACITY_STRIDE),
        ("sh", scene.sh.len(), SH_STRIDE),
    ] {
        if got != n * stride {
            return Err(McmcError::Length {
                what,
                got,
                expected: n * stride,
                num_gaussians: n,
            });
        }
    }
    Ok(n)
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// Binomial coefficients `C(n, k)`, `n < size`, as f64.
#[derive(Clone, Debug, PartialEq)]
pub struct Binomials {
    size: usize,
    table: Vec<f64>,
}

impl Binomials {
    pub fn new(size: usize) -> Self {
        let size = size.max(1);
        let mut table = vec![0.0; size * size];
        for n in 0..size {
            table[n * size] = 1.0;
            for k in 1..=n {
                table[n * size + k] = table[(n - 1) * size + k - 1]
                    + if k < n {
                        table[(n - 1) * size + k]
                    } else {
                        0.0
                    };
            }
        }
        Self { size, table }
    }

    /// `C(n, k)` (0 for `k > n`); `n < size`.
    pub fn get(&self, n: usize, k: usize) -> f64 {
        if k > n {
            0.0
        } else {
            self.table[n * self.size + k]
        }
    }

    /// Largest `n + 1` the table serves (the cap on the copy count).
    pub fn size(&self) -> usize {
        self.size
    }
}

/// The MCMC paper's split of one Gaussian into `ratio` identical ones (module docs): the new
/// opacity (before clamping) and scales. `ratio` is clamped to `1..=binomials.size()`.
pub fn relocation_update(
    opacity: f64,
    scales: [f64; 3],
    ratio: usize,
    binomials: &Binomials,
) -> (f64, [f64; 3]) {
    let n = ratio.clamp(1, binomials.size());
    // 1 − (1 − o)^(1/n) without losing tiny opacities to rounding.
    let new_opacity = -((-opacity).ln_1p() / n as f64).exp_m1();
    let mut denom = 0.0;
    for i in 1..=n {
        for k in 0..i {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            denom += binomials.get(i - 1, k) * sign * new_opacity.powi(k as i32 + 1)
                / ((k + 1) as f64).sqrt();
        }
    }
    // D > 0 for 0 < o' ≤ 1; a zero or NaN opacity (D = 0) keeps the scales.
    let coeff = if denom > 0.0 { opacity / denom } else { 1.0 };
    (new_opacity, scales.map(|s| coeff * s))
}

/// True at the steps where [`refine`] runs (gsplat: `start < step < stop`, `step % every == 0`).
pub fn should_refine(step: u64, options: &McmcOptions) -> bool {
    options.refine_every > 0
        && step > options.refine_start
        && step < options.refine_stop
        && step % options.refine_every == 0
}

/// What one refinement changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RefineReport {
    /// `(dead target, live source)` pairs of the relocation.
    pub relocations: Vec<(usize, usize)>,
    /// Live Gaussians sampled as relocation sources (sorted, unique).
    pub relocation_sources: Vec<usize>,
    /// Gaussians sampled as growth sources (sorted, unique); their opacity and scale changed.
    pub growth_sources: Vec<usize>,
    /// Indices of the appended Gaussians.
    pub added: Range<usize>,
}

impl RefineReport {
    /// Existing Gaussians whose Adam moments must be zeroed (module docs), sorted, unique.
    pub fn moments_to_reset(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .relocations
            .iter()
            .map(|&(target, _)| target)
            .chain(self.relocation_sources.iter().copied())
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Number of Gaussians after the refinement.
    pub fn num_gaussians(&self) -> usize {
        self.added.end
    }
}

/// `count` indices drawn with replacement from `candidates` with probability ∝ `weights`
/// (inverse CDF on f64 prefix sums; empty when the weights sum to zero).
fn sample_proportional(
    candidates: &[usize],
    weights: &[f64],
    count: usize,
    rng: &mut impl Rng,
) -> Vec<usize> {
    let mut cdf = Vec::with_capacity(weights.len());
    let mut total = 0.0;
    for &w in weights {
        total += w;
        cdf.push(total);
    }
    if total.is_nan() || total <= 0.0 || candidates.is_empty() {
        return Vec::new();
    }
    (0..count)
        .map(|_| {
            let u = rng.gen::<f64>() * total;
            let i = cdf.partition_point(|&c| c <= u).min(candidates.len() - 1);
            candidates[i]
        })
        .collect()
}

/// Splits each sampled source's opacity and scale among itself and its copies; returns the
/// sorted unique sources.
fn update_sources(
    scene: &mut ParamArrays,
    sampled: &[usize],
    options: &McmcOptions,
    binomials: &Binomials,
) -> Result<Vec<usize>, McmcError> {
    let mut sources = sampled.to_vec();
    sources.sort_unstable();
    let mut counted: Vec<(usize, usize)> = Vec::new();
    for s in sources {
        match counted.last_mut() {
            Some((last, c)) if *last == s => *c += 1,
            _ => counted.push((s, 1)),
        }
    }
    let max_opacity = 1.0 - f32::EPSILON as f64;
    let (o, l) = (group(scene, OPACITY_LOGITS)?, group(scene, LOG_SCALES)?);
    for &(s, count) in &counted {
        let opacity = sigmoid(scene.values[o][s] as f64);
        let ls = &mut scene.values[l][s * LOG_SCALE_STRIDE..][..LOG_SCALE_STRIDE];
        let scales = [ls[0], ls[1], ls[2]].map(|v| (v as f64).exp());
        let (new_opacity, new_scales) = relocation_update(opacity, scales, count + 1, binomials);
        let new_opacity = new_opacity.clamp(options.min_opacity, max_opacity);
        for (dst, s) in ls.iter_mut().zip(new_scales) {
            *dst = s.ln() as f32;
        }
        scene.values[o][s] = logit(new_opacity) as f32;
    }
    Ok(counted.into_iter().map(|(s, _)| s).collect())
}

/// The index of the group MCMC reads by name.
fn group(scene: &ParamArrays, name: &'static str) -> Result<usize, McmcError> {
    scene.index(name).ok_or(McmcError::MissingGroup(name))
}

/// Step 1 of a refinement (module docs); fills `relocations` and `relocation_sources`.
pub fn relocate_dead(
    scene: &mut ParamArrays,
    options: &McmcOptions,
    rng: &mut impl Rng,
    report: &mut RefineReport,
) -> Result<(), McmcError> {
    let n = scene.check()?;
    let logits = &scene.values[group(scene, OPACITY_LOGITS)?];
    let opacities: Vec<f64> = logits.iter().map(|&l| sigmoid(l as f64)).collect();
    let dead: Vec<usize> = (0..n)
        .filter(|&i| !logits[i].is_finite() || opacities[i] < options.min_opacity)
        .collect();
    let alive: Vec<usize> = (0..n)
        .filter(|&i| logits[i].is_finite() && opacities[i] >= options.min_opacity)
        .collect();
    if dead.is_empty() || alive.is_empty() {
        return Ok(());
    }
    let weights: Vec<f64> = alive.iter().map(|&i| opacities[i]).collect();
    let sampled = sample_proportional(&alive, &weights, dead.len(), rng);
    if sampled.is_empty() {
        return Ok(());
    }
    let binomials = Binomials::new(options.max_ratio);
    report.relocation_sources = update_sources(scene, &sampled, options, &binomials)?;
    for (&target, &source) in dead.iter().zip(&sampled) {
        scene.copy_gaussian(source, target);
        report.relocations.push((target, source));
    }
    Ok(())
}

/// Step 2 of a refinement (module docs); fills `growth_sources` and `added`.
pub fn add_new(
    scene: &mut ParamArrays,
    options: &McmcOptions,
    rng: &mut impl Rng,
    report: &mut RefineReport,
) -> Result<(), McmcError> {
    let n = scene.check()?;
    report.added = n..n;
    let target = options
        .cap_max
        .min(((1.0 + options.grow_rate) * n as f64).floor() as usize);
    let count = target.saturating_sub(n);
    if count == 0 {
        return Ok(());
    }
    let all: Vec<usize> = (0..n).collect();
    let weights: Vec<f64> = scene.values[group(scene, OPACITY_LOGITS)?]
        .iter()
        .map(|&l| {
            if l.is_finite() {
                sigmoid(l as f64)
            } else {
                0.0
            }
        })
        .collect();
    let sampled = sample_proportional(&all, &weights, count, rng);
    let binomials = Binomials::new(options.max_ratio);
    report.growth_sources = update_sources(scene, &sampled, options, &binomials)?;
    for &source in &sampled {
        scene.push_copy(source);
    }
    report.added = n..n + sampled.len();
    Ok(())
}

/// One refinement: relocation, then growth (gsplat's order). Call at [`should_refine`] steps.
pub fn refine(
    scene: &mut ParamArrays,
    options: &McmcOptions,
    rng: &mut impl Rng,
) -> Result<RefineReport, McmcError> {
    let mut report = RefineReport::default();
    relocate_dead(scene, options, rng, &mut report)?;
    add_new(scene, options, rng, &mut report)?;
    Ok(report)
}

/// Zeroes the moments [`RefineReport::moments_to_reset`] names and grows `moments` (an Adam
/// first- or second-moment table) with zeros to the new count.
pub fn reset_moments(moments: &mut ParamArrays, report: &RefineReport) -> Result<(), McmcError> {
    moments.check()?;
    moments.zero_rows_and_grow(&report.moments_to_reset(), report.num_gaussians());
    Ok(())
}

/// World covariance `R diag(s²) Rᵀ` of Gaussian `i`, `None` for a zero or non-finite quaternion
/// or non-finite scales.
fn covariance(scene: &SceneArrays, i: usize) -> Option<Matrix3<f64>> {
    let q = &scene.quats[i * QUAT_STRIDE..][..QUAT_STRIDE];
    let q = [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64];
    let ls = &scene.log_scales[i * LOG_SCALE_STRIDE..][..LOG_SCALE_STRIDE];
    let s2 = Vector3::new(ls[0] as f64, ls[1] as f64, ls[2] as f64).map(|v| (2.0 * v).exp());
    let finite = q.iter().chain(s2.iter()).all(|v| v.is_finite());
    if !finite || q.iter().all(|&v| v == 0.0) {
        return None;
    }
    let r = quat_to_rotation(&normalize_quat(q));
    Some(r * Matrix3::from_diagonal(&s2) * r.transpose())
}

/// `means += Σ ε · σ(−k(o − t)) · lr_means · noise_lr` with ε the draws of
/// [`super::mcmc_gpu::normal_sample`] for `(draw.seed, draw.step)`: the CPU twin of
/// [`super::mcmc_gpu::McmcKernels::encode_perturb_means`], which training runs. Non-finite
/// noise (a degenerate covariance) leaves the mean as it is.
pub fn inject_position_noise(
    scene: &mut SceneArrays,
    draw: NoiseDraw,
    options: &McmcOptions,
) -> Result<(), McmcError> {
    let n = check_scene(scene)?;
    let scaler = draw.lr_means * options.noise_lr;
    for i in 0..n {
        let o = sigmoid(scene.opacity_logits[i] as f64);
        let gate = sigmoid(-options.noise_gate_sharpness * (o - options.noise_gate_opacity));
        let Some(cov) = covariance(scene, i) else {
            continue;
        };
        let eps = Vector3::from_fn(|k, _| normal_sample(draw.seed, draw.step, (3 * i + k) as u32));
        let noise = cov * eps * (scaler * gate);
        if !noise.iter().all(|v| v.is_finite()) {
            continue;
        }
        let mean = &mut scene.means[i * MEAN_STRIDE..][..MEAN_STRIDE];
        for (m, d) in mean.iter_mut().zip(noise.iter()) {
            *m = (*m as f64 + d) as f32;
        }
    }
    Ok(())
}

/// Adds the gradients of `λ_o·mean(o) + λ_Σ·mean(s)` (module docs) to `grads` (scene layout;
/// only `opacity_logits` and `log_scales` change) and returns that loss.
pub fn add_regularizer_grads(
    scene: &SceneArrays,
    grads: &mut SceneArrays,
    options: &McmcOptions,
) -> Result<f64, McmcError> {
    let n = check_scene(scene)?;
    let n_grads = check_scene(grads)?;
    if n_grads != n {
        return Err(McmcError::Length {
            what: "gradient opacity_logits",
            got: n_grads,
            expected: n,
            num_gaussians: n,
        });
    }
    if n == 0 {
        return Ok(0.0);
    }
    let mut loss = 0.0;
    let w_o = options.opacity_reg / n as f64;
    for (g, &l) in grads.opacity_logits.iter_mut().zip(&scene.opacity_logits) {
        let o = sigmoid(l as f64);
        loss += w_o * o;
        *g = (*g as f64 + w_o * o * (1.0 - o)) as f32;
    }
    let w_s = options.scale_reg / (LOG_SCALE_STRIDE * n) as f64;
    for (g, &ls) in grads.log_scales.iter_mut().zip(&scene.log_scales) {
        let s = (ls as f64).exp();
        loss += w_s * s;
        *g = (*g as f64 + w_s * s) as f32;
    }
    Ok(loss)
}

#[cfg(test)]
mod tests;
