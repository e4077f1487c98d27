//! LighterGlue: XFeat's LightGlue variant (kornia `kornia/feature/lightglue.py`, `"xfeat"` preset), on
//! candle, CPU, float32.
//!
//! Configuration (fixed by the weights): input_dim 64 → descriptor_dim 96, 6 transformer layers, 1 head,
//! no scale/orientation input, no early stopping (depth_confidence −1). Point pruning (width_confidence) and the
//! match threshold are [`LighterGlueOptions`].
//!
//! What the port reproduces of kornia's forward pass, for one pair on the CPU:
//! - keypoints normalised as `(k − size/2) / (max(W, H)/2)`; kornia raises for a result outside [−1, 1], so does
//!   this ([`LighterGlueError::KeypointOutOfRange`]);
//! - descriptors `input_proj` 64→96; rotary encoding: `p = k·Wrᵀ` (48 frequencies), cos/sin each
//!   `repeat_interleave(2)`, applied as `t·cos + rotate_half(t)·sin` with `rotate_half(t)[2i] = −t[2i+1]`,
//!   `rotate_half(t)[2i+1] = t[2i]`;
//! - self block (shared by both images): `Wqkv` output unflattened `(heads=1, 96, 3)`, i.e. q, k, v are the output
//!   columns 0, 3, 6, … / 1, 4, 7, … / 2, 5, 8, …; rotary on q and k; SDPA with scale 1/√96; `out_proj`;
//!   `x + ffn([x ‖ msg])` with ffn = Linear 192→192, LayerNorm (ε 1e-5), exact (erf) GELU, Linear 192→96;
//! - cross block: shared `to_qk` and `to_v`, `m0 = softmax(qk0·qk1ᵀ/√96)·v1`, `m1 = softmax(qk1·qk0ᵀ/√96)·v0`,
//!   `to_out`, the same kind of ffn, no positional encoding;
//! - point pruning after layers 0–4: kornia's CPU keypoint threshold is −1, so it runs at every such layer for any
//!   number of points; a point stays while `sigmoid(matchability_i(desc)) > 1 − width_confidence` (token confidence
//!   plays no part, it only exists with early stopping);
//! - assignment with the last layer's head: `m = final_proj(desc)/96^¼`, `sim = m0·m1ᵀ`,
//!   `scores = log_softmax_rows(sim) + log_softmax_cols(sim) + logσ(z0) + logσ(z1)ᵀ` (the dustbin row and column
//!   take no part in the match filter, so they are not built), mutual argmax, `exp(max) > filter_threshold`;
//! - matches in ascending order of the image-0 index, indices mapped back through the pruning.
//!
//! The dense work runs as candle matmuls (row blocks of ≈2 MiB, so no N×N matrix is ever whole); the row softmax,
//! the log-sum-exp/argmax of the assignment and the fused bias+LayerNorm+GELU are small vectorised row kernels
//! (AVX2+FMA chosen at run time, plain Rust otherwise), run in parallel over rows with rayon. GELU's erf is the
//! Abramowitz–Stegun 7.1.26 polynomial that torch's vectorised CPU kernels use (|error| ≤ 1.5e-7).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use rayon::prelude::*;

const INPUT_DIM: usize = 64;
const DIM: usize = 96;
const N_LAYERS: usize = 6;
const LN_EPS: f64 = 1e-5;

/// Errors of [`LighterGlue`].
#[derive(Debug, thiserror::Error)]
pub enum LighterGlueError {
    #[error("LighterGlue weights not found at {}", .0.display())]
    MissingFile(PathBuf),
    #[error("cannot read LighterGlue weights {}: {source}", .path.display())]
    Read {
        path: PathBuf,
        source: candle_core::Error,
    },
    #[error("LighterGlue weights {}: tensor `{name}` is missing", .path.display())]
    MissingTensor { path: PathBuf, name: String },
    #[error(
        "LighterGlue weights {}: tensor `{name}` has shape {got:?}, expected {expected:?}",
        .path.display()
    )]
    BadShape {
        path: PathBuf,
        name: String,
        got: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error("LighterGlue input: {0}")]
    Input(String),
    #[error(
        "LighterGlue input: keypoint {index} of image {image} ({x}, {y}) lies outside the image of size {width}x{height}"
    )]
    KeypointOutOfRange {
        image: usize,
        index: usize,
        x: f32,
        y: f32,
        width: u32,
        height: u32,
    },
    #[error("LighterGlue: {0}")]
    Candle(#[from] candle_core::Error),
}

type Result<T> = std::result::Result<T, LighterGlueError>;

/// Run-time options of [`LighterGlue::match_pair`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LighterGlueOptions {
    /// Minimum match probability `exp(max log-assignment)` (kornia `filter_threshold`, 0.1).
    pub filter_threshold: f32,
    /// Point pruning: after layers 0–4 a point stays while its matchability exceeds `1 − width_confidence`
    /// (kornia `width_confidence`, 0.95 for XFeat). A value ≤ 0 disables pruning.
    pub width_confidence: f32,
}

impl Default for LighterGlueOptions {
    fn default() -> Self {
        Self {
            filter_threshold: 0.1,
            width_confidence: 0.95,
        }
    }
}

/// One match: keypoint `index0` of image 0 with keypoint `index1` of image 1, probability `score`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    pub index0: u32,
    pub index1: u32,
    pub score: f32,
}

/// A linear layer, weight stored transposed `(in, out)` and contiguous, bias `(1, out)`.
#[derive(Debug, Clone)]
struct Linear {
    w_t: Tensor,
    b: Tensor,
}

impl Linear {
    fn new(w: &Tensor, b: &Tensor) -> candle_core::Result<Self> {
        let out = w.dim(0)?;
        Ok(Self {
            w_t: w.t()?.contiguous()?,
            b: b.reshape((1, out))?,
        })
    }

    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.matmul(&self.w_t)?.broadcast_add(&self.b)
    }
}

#[derive(Debug, Clone)]
struct Ffn {
    /// First linear layer's weight, transposed `(192, 192)`; its bias is applied by `norm`.
    l1_w_t: Tensor,
    /// Bias of the first layer, LayerNorm (ε 1e-5) and exact GELU, fused into one pass over the rows.
    norm: BiasLayerNormGelu,
    l2: Linear,
}

impl Ffn {
    /// `Linear → LayerNorm → GELU(erf) → Linear` on `[x ‖ msg]`.
    fn forward(&self, x: &Tensor, msg: &Tensor) -> candle_core::Result<Tensor> {
        let h = Tensor::cat(&[x, msg], 1)?.matmul(&self.l1_w_t)?;
        let h = match h.dtype() {
            DType::F32 => {
                // `h` is a fresh matmul output that nothing else refers to.
                h.inplace_op1(&self.norm)?;
                h
            }
            _ => self.norm.forward_generic(&h)?, // the f64 check in the tests
        };
        self.l2.forward(&h)
    }
}

/// In-place `gelu(layer_norm(h + bias))` over the rows of a contiguous f32 `(n, 192)` tensor.
#[derive(Debug, Clone)]
struct BiasLayerNormGelu {
    bias: Vec<f32>,
    ln_w: Vec<f32>,
    ln_b: Vec<f32>,
}

impl BiasLayerNormGelu {
    fn row(&self, r: &mut [f32]) {
        kernels::bias_layer_norm_gelu(r, &self.bias, &self.ln_w, &self.ln_b, LN_EPS as f32);
    }

    /// The same with candle ops, any float dtype.
    fn forward_generic(&self, h: &Tensor) -> candle_core::Result<Tensor> {
        let (dt, dev, n) = (h.dtype(), h.device(), self.bias.len());
        let t = |v: &[f32]| Tensor::from_slice(v, (1, n), dev)?.to_dtype(dt);
        let h = h.broadcast_add(&t(&self.bias)?)?;
        let mean = h.mean_keepdim(1)?;
        let c = h.broadcast_sub(&mean)?;
        let var = c.sqr()?.mean_keepdim(1)?;
        let rstd = (var + LN_EPS)?.sqrt()?.recip()?;
        c.broadcast_mul(&rstd)?
            .broadcast_mul(&t(&self.ln_w)?)?
            .broadcast_add(&t(&self.ln_b)?)?
            .gelu_erf()
    }
}

impl candle_core::InplaceOp1 for BiasLayerNormGelu {
    fn name(&self) -> &'static str {
        "lighterglue-bias-layernorm-gelu"
    }

    fn cpu_fwd(
        &self,
        storage: &mut candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<()> {
        let candle_core::CpuStorage::F32(v) = storage else {
            candle_core::bail!("layer norm: f32 only")
        };
        let Some((a, b)) = layout.contiguous_offsets() else {
            candle_core::bail!("layer norm: contiguous input only")
        };
        let n = self.bias.len();
        if layout.dims().last() != Some(&n) {
            candle_core::bail!("layer norm: rows of {n} expected, got {:?}", layout.dims())
        }
        v[a..b].par_chunks_mut(n).for_each(|r| self.row(r));
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct SelfBlock {
    /// Rows reordered to `[q | rotate_half(q) | k | rotate_half(k) | v]`, 5·96 outputs.
    qkv: Linear,
    out: Linear,
    ffn: Ffn,
}

#[derive(Debug, Clone)]
struct CrossBlock {
    /// `[to_qk | to_v]`, 2·96 outputs.
    qkv: Linear,
    out: Linear,
    ffn: Ffn,
}

#[derive(Debug, Clone)]
struct Assignment {
    final_proj: Linear,
    matchability: Linear,
}

/// The LighterGlue matcher with its weights.
#[derive(Debug, Clone)]
pub struct LighterGlue {
    input_proj: Linear,
    /// `posenc.Wr` with each row repeated twice (`repeat_interleave(2)` of the frequencies), transposed `(2, 96)`.
    wr_t: Tensor,
    self_blocks: Vec<SelfBlock>,
    cross_blocks: Vec<CrossBlock>,
    assignment: Vec<Assignment>,
}

/// Canonical kornia parameter name of a checkpoint key: strip `matcher.`, rename the old
/// `self_attn.{i}` / `cross_attn.{i}` to `transformers.{i}.self_attn` / `.cross_attn` (kornia's string replace).
fn canonical_name(key: &str) -> String {
    let mut k = key.strip_prefix("matcher.").unwrap_or(key).to_string();
    for i in 0..N_LAYERS {
        k = k.replace(
            &format!("self_attn.{i}"),
            &format!("transformers.{i}.self_attn"),
        );
        k = k.replace(
            &format!("cross_attn.{i}"),
            &format!("transformers.{i}.cross_attn"),
        );
    }
    k
}

struct Weights<'a> {
    map: HashMap<String, Tensor>,
    path: &'a Path,
}

impl Weights<'_> {
    fn get(&self, name: &str, shape: &[usize]) -> Result<Tensor> {
        let t = self
            .map
            .get(name)
            .ok_or_else(|| LighterGlueError::MissingTensor {
                path: self.path.to_path_buf(),
                name: name.to_string(),
            })?;
        if t.dims() != shape {
            return Err(LighterGlueError::BadShape {
                path: self.path.to_path_buf(),
                name: name.to_string(),
                got: t.dims().to_vec(),
                expected: shape.to_vec(),
            });
        }
        Ok(t.to_dtype(DType::F32)?.to_device(&Device::Cpu)?)
    }

    fn linear(&self, prefix: &str, out: usize, inp: usize) -> Result<Linear> {
        let w = self.get(&format!("{prefix}.weight"), &[out, inp])?;
        let b = self.get(&format!("{prefix}.bias"), &[out])?;
        Ok(Linear::new(&w, &b)?)
    }

    fn ffn(&self, prefix: &str) -> Result<Ffn> {
        let w1 = self.get(&format!("{prefix}.ffn.0.weight"), &[2 * DIM, 2 * DIM])?;
        let vec = |name: String| -> Result<Vec<f32>> {
            Ok(self.get(&name, &[2 * DIM])?.to_vec1::<f32>()?)
        };
        Ok(Ffn {
            l1_w_t: w1.t()?.contiguous()?,
            norm: BiasLayerNormGelu {
                bias: vec(format!("{prefix}.ffn.0.bias"))?,
                ln_w: vec(format!("{prefix}.ffn.1.weight"))?,
                ln_b: vec(format!("{prefix}.ffn.1.bias"))?,
            },
            l2: self.linear(&format!("{prefix}.ffn.3"), DIM, 2 * DIM)?,
        })
    }
}

/// Rows of a `(rows, cols)` weight (or `(rows,)` bias) as plain vectors.
fn rows_of(t: &Tensor) -> candle_core::Result<Vec<Vec<f32>>> {
    match t.rank() {
        1 => Ok(t.to_vec1::<f32>()?.into_iter().map(|v| vec![v]).collect()),
        _ => t.to_vec2::<f32>(),
    }
}

/// Self-attention projection with rows `[q | rotate_half(q) | k | rotate_half(k) | v]` from kornia's `Wqkv`,
/// whose output is unflattened `(heads=1, 96, 3)`: q_j = row 3j, k_j = row 3j+1, v_j = row 3j+2.
/// `rotate_half` is a signed permutation, so folding it into the rows is exact.
fn reorder_qkv(t: &Tensor) -> candle_core::Result<Tensor> {
    let rows = rows_of(t)?;
    let part = |c: usize| -> Vec<Vec<f32>> { (0..DIM).map(|j| rows[3 * j + c].clone()).collect() };
    let rot = |p: &[Vec<f32>]| -> Vec<Vec<f32>> {
        (0..DIM)
            .map(|j| {
                if j % 2 == 0 {
                    p[j + 1].iter().map(|v| -v).collect()
                } else {
                    p[j - 1].clone()
                }
            })
            .collect()
    };
    let (q, k, v) = (part(0), part(1), part(2));
    let all: Vec<Vec<f32>> = [q.clone(), rot(&q), k.clone(), rot(&k), v].concat();
    let cols = all[0].len();
    let flat: Vec<f32> = all.into_iter().flatten().collect();
    if t.rank() == 1 {
        Tensor::from_vec(flat, 5 * DIM, &Device::Cpu)
    } else {
        Tensor::from_vec(flat, (5 * DIM, cols), &Device::Cpu)
    }
}

/// `log σ(z)` without overflow (torch's logsigmoid: `min(z, 0) − log1p(exp(−|z|))`).
fn log_sigmoid(z: f32) -> f32 {
    z.min(0.0) - (-z.abs()).exp().ln_1p()
}

/// Intermediate states of one forward pass, for comparing with the reference.
#[cfg_attr(not(test), allow(dead_code))]
#[derive(Debug, Default)]
struct Trace {
    /// Descriptors after each layer (image 0, image 1), before that layer's pruning.
    desc: Vec<(Tensor, Tensor)>,
    /// Matchability probabilities after layers 0–4 (both images stacked).
    matchability: Vec<Vec<f32>>,
    /// Original keypoint indices kept after the pruning of layers 0–4.
    kept: Vec<(Vec<u32>, Vec<u32>)>,
    /// Log-assignment `(n0, n1)` block, without dustbins.
    scores: Option<Tensor>,
}

mod forward;
mod kernels;
#[cfg(test)]
mod tests;
