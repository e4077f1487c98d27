//! The forward pass of [`LighterGlue`]: encoding, the six layers with pruning, the assignment.

use super::*;

impl LighterGlue {
    /// Loads `xfeat-lighterglue.pt` (a torch zip checkpoint; `matcher.*` tensors, `extractor.*` ignored).
    pub fn load(path: &Path) -> Result<Self> {
        if !path.is_file() {
            return Err(LighterGlueError::MissingFile(path.to_path_buf()));
        }
        let tensors =
            candle_core::pickle::read_all(path).map_err(|source| LighterGlueError::Read {
                path: path.to_path_buf(),
                source,
            })?;
        let map = tensors
            .into_iter()
            .filter(|(k, _)| !k.starts_with("extractor."))
            .map(|(k, t)| (canonical_name(&k), t))
            .collect();
        Self::from_tensors(map, path)
    }

    /// Builds the matcher from tensors with canonical kornia names; `path` only names the source in errors.
    pub(super) fn from_tensors(map: HashMap<String, Tensor>, path: &Path) -> Result<Self> {
        let w = Weights { map, path };
        let input_proj = w.linear("input_proj", DIM, INPUT_DIM)?;
        let wr = w.get("posenc.Wr.weight", &[DIM / 2, 2])?;
        let idx: Vec<u32> = (0..DIM as u32).map(|j| j / 2).collect();
        let wr_t = wr
            .index_select(&Tensor::from_vec(idx, DIM, &Device::Cpu)?, 0)?
            .t()?
            .contiguous()?;
        let mut self_blocks = Vec::with_capacity(N_LAYERS);
        let mut cross_blocks = Vec::with_capacity(N_LAYERS);
        let mut assignment = Vec::with_capacity(N_LAYERS);
        for i in 0..N_LAYERS {
            let p = format!("transformers.{i}.self_attn");
            let wqkv = w.get(&format!("{p}.Wqkv.weight"), &[3 * DIM, DIM])?;
            let bqkv = w.get(&format!("{p}.Wqkv.bias"), &[3 * DIM])?;
            self_blocks.push(SelfBlock {
                qkv: Linear::new(&reorder_qkv(&wqkv)?, &reorder_qkv(&bqkv)?)?,
                out: w.linear(&format!("{p}.out_proj"), DIM, DIM)?,
                ffn: w.ffn(&p)?,
            });
            let p = format!("transformers.{i}.cross_attn");
            let wqk = w.get(&format!("{p}.to_qk.weight"), &[DIM, DIM])?;
            let bqk = w.get(&format!("{p}.to_qk.bias"), &[DIM])?;
            let wv = w.get(&format!("{p}.to_v.weight"), &[DIM, DIM])?;
            let bv = w.get(&format!("{p}.to_v.bias"), &[DIM])?;
            cross_blocks.push(CrossBlock {
                qkv: Linear::new(
                    &Tensor::cat(&[&wqk, &wv], 0)?,
                    &Tensor::cat(&[&bqk, &bv], 0)?,
                )?,
                out: w.linear(&format!("{p}.to_out"), DIM, DIM)?,
                ffn: w.ffn(&p)?,
            });
            let p = format!("log_assignment.{i}");
            assignment.push(Assignment {
                final_proj: w.linear(&format!("{p}.final_proj"), DIM, DIM)?,
                matchability: w.linear(&format!("{p}.matchability"), 1, DIM)?,
            });
        }
        Ok(Self {
            input_proj,
            wr_t,
            self_blocks,
            cross_blocks,
            assignment,
        })
    }

    /// Matches two XFeat feature sets. `kpts*` are (x, y) pixels of each image, `desc*` the L2-normalised 64-D
    /// descriptors row-major (`N·64` values), `size*` the image size `(width, height)` the keypoints refer to.
    /// Returns the matches in ascending order of `index0`.
    #[allow(clippy::too_many_arguments)]
    pub fn match_pair(
        &self,
        kpts0: &[[f32; 2]],
        desc0: &[f32],
        size0: (u32, u32),
        kpts1: &[[f32; 2]],
        desc1: &[f32],
        size1: (u32, u32),
        options: &LighterGlueOptions,
    ) -> Result<Vec<Match>> {
        self.run(
            [kpts0, kpts1],
            [desc0, desc1],
            [size0, size1],
            options,
            None,
        )
    }

    pub(super) fn run(
        &self,
        kpts: [&[[f32; 2]]; 2],
        desc: [&[f32]; 2],
        size: [(u32, u32); 2],
        options: &LighterGlueOptions,
        mut trace: Option<&mut Trace>,
    ) -> Result<Vec<Match>> {
        let dev = Device::Cpu;
        for im in 0..2 {
            if desc[im].len() != kpts[im].len() * INPUT_DIM {
                return Err(LighterGlueError::Input(format!(
                    "image {im}: {} keypoints but {} descriptor values (expected {} × {INPUT_DIM})",
                    kpts[im].len(),
                    desc[im].len(),
                    kpts[im].len()
                )));
            }
            if size[im].0 == 0 || size[im].1 == 0 {
                return Err(LighterGlueError::Input(format!(
                    "image {im}: empty image size {:?}",
                    size[im]
                )));
            }
        }
        let (mut n0, mut n1) = (kpts[0].len(), kpts[1].len());
        if n0 == 0 || n1 == 0 {
            return Ok(Vec::new());
        }
        // Keypoint normalisation in f32 as kornia: (k − size/2) / (max(W, H)/2).
        let mut knorm = Vec::with_capacity(2 * (n0 + n1));
        for im in 0..2 {
            let (w, h) = size[im];
            let shift = [w as f32 / 2.0, h as f32 / 2.0];
            let scale = w.max(h) as f32 / 2.0;
            for (index, k) in kpts[im].iter().enumerate() {
                let n = [(k[0] - shift[0]) / scale, (k[1] - shift[1]) / scale];
                if !n.iter().all(|v| (-1.0..=1.0).contains(v)) {
                    return Err(LighterGlueError::KeypointOutOfRange {
                        image: im,
                        index,
                        x: k[0],
                        y: k[1],
                        width: w,
                        height: h,
                    });
                }
                knorm.extend_from_slice(&n);
            }
        }
        let knorm = Tensor::from_vec(knorm, (n0 + n1, 2), &dev)?;
        let d_all = Tensor::cat(
            &[
                Tensor::from_slice(desc[0], (n0, INPUT_DIM), &dev)?,
                Tensor::from_slice(desc[1], (n1, INPUT_DIM), &dev)?,
            ],
            0,
        )?;
        // Both images' rows stacked: rows 0..n0 are image 0, n0..n0+n1 image 1.
        let mut x = self.input_proj.forward(&d_all)?;
        let proj = knorm.matmul(&self.wr_t)?;
        let (mut cos, mut sin) = (proj.cos()?, proj.sin()?);
        let mut ind0: Vec<u32> = (0..n0 as u32).collect();
        let mut ind1: Vec<u32> = (0..n1 as u32).collect();
        // kornia compares the f32 sigmoid with the Python float `1 - width_confidence`, i.e. with that double
        // rounded to f32. Going through the option's shortest decimal (0.95 → "0.95") reproduces it.
        let prune_th = options
            .width_confidence
            .to_string()
            .parse::<f64>()
            .map(|wc| (1.0 - wc) as f32)
            .unwrap_or(1.0 - options.width_confidence);
        for i in 0..N_LAYERS {
            x = self.self_block(i, &x, &cos, &sin, n0, n1)?;
            x = self.cross_block(i, &x, n0, n1)?;
            if let Some(t) = trace.as_deref_mut() {
                t.desc.push((x.narrow(0, 0, n0)?, x.narrow(0, n0, n1)?));
            }
            if i == N_LAYERS - 1 || options.width_confidence <= 0.0 {
                continue;
            }
            let z = self.assignment[i]
                .matchability
                .forward(&x)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            let p: Vec<f32> = z.iter().map(|z| 1.0 / (1.0 + (-z).exp())).collect();
            let keep: Vec<u32> = (0..(n0 + n1) as u32)
                .filter(|&r| p[r as usize] > prune_th)
                .collect();
            if let Some(t) = trace.as_deref_mut() {
                t.matchability.push(p.clone());
            }
            if keep.len() == n0 + n1 {
                if let Some(t) = trace.as_deref_mut() {
                    t.kept.push((ind0.clone(), ind1.clone()));
                }
                continue;
            }
            let split = keep.partition_point(|&r| (r as usize) < n0);
            ind0 = keep[..split].iter().map(|&r| ind0[r as usize]).collect();
            ind1 = keep[split..]
                .iter()
                .map(|&r| ind1[r as usize - n0])
                .collect();
            if let Some(t) = trace.as_deref_mut() {
                t.kept.push((ind0.clone(), ind1.clone()));
            }
            (n0, n1) = (ind0.len(), ind1.len());
            if n0 == 0 || n1 == 0 {
                // kornia returns no matches when pruning emptied an image.
                return Ok(Vec::new());
            }
            let keep = Tensor::from_vec(keep, n0 + n1, &dev)?;
            x = x.index_select(&keep, 0)?;
            cos = cos.index_select(&keep, 0)?;
            sin = sin.index_select(&keep, 0)?;
        }
        self.assign(&x, n0, n1, &ind0, &ind1, options, trace)
    }

    pub(super) fn self_block(
        &self,
        i: usize,
        x: &Tensor,
        cos: &Tensor,
        sin: &Tensor,
        n0: usize,
        n1: usize,
    ) -> candle_core::Result<Tensor> {
        let b = &self.self_blocks[i];
        let qkv = b.qkv.forward(x)?;
        let part = |c: usize| qkv.narrow(1, c * DIM, DIM);
        let q = (part(0)?.mul(cos)? + part(1)?.mul(sin)?)?;
        let k = (part(2)?.mul(cos)? + part(3)?.mul(sin)?)?;
        let v = part(4)?;
        let q = q.affine(1.0 / (DIM as f64).sqrt(), 0.0)?;
        let attend = |s: usize, n: usize| {
            attention(
                &q.narrow(0, s, n)?,
                &k.narrow(0, s, n)?,
                &v.narrow(0, s, n)?,
            )
        };
        let ctx = Tensor::cat(&[attend(0, n0)?, attend(n0, n1)?], 0)?;
        let msg = b.out.forward(&ctx)?;
        x + b.ffn.forward(x, &msg)?
    }

    pub(super) fn cross_block(
        &self,
        i: usize,
        x: &Tensor,
        n0: usize,
        n1: usize,
    ) -> candle_core::Result<Tensor> {
        let b = &self.cross_blocks[i];
        let qkv = b.qkv.forward(x)?;
        let qk = qkv.narrow(1, 0, DIM)?;
        let v = qkv.narrow(1, DIM, DIM)?;
        let scale = 1.0 / (DIM as f64).sqrt();
        let qs = qk.affine(scale, 0.0)?;
        let (qk0, qk1) = (qk.narrow(0, 0, n0)?, qk.narrow(0, n0, n1)?);
        let (qs0, qs1) = (qs.narrow(0, 0, n0)?, qs.narrow(0, n0, n1)?);
        let (v0, v1) = (v.narrow(0, 0, n0)?, v.narrow(0, n0, n1)?);
        // Both directions as row softmaxes of their own similarity matrix (two GEMMs, not a transpose).
        let m0 = attention(&qs0, &qk1, &v1)?;
        let m1 = attention(&qs1, &qk0, &v0)?;
        let msg = b.out.forward(&Tensor::cat(&[m0, m1], 0)?)?;
        x + b.ffn.forward(x, &msg)?
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn assign(
        &self,
        x: &Tensor,
        n0: usize,
        n1: usize,
        ind0: &[u32],
        ind1: &[u32],
        options: &LighterGlueOptions,
        trace: Option<&mut Trace>,
    ) -> Result<Vec<Match>> {
        let head = &self.assignment[N_LAYERS - 1];
        let md = head
            .final_proj
            .forward(x)?
            .affine(1.0 / (DIM as f64).powf(0.25), 0.0)?;
        let z = head
            .matchability
            .forward(x)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let (md0, md1) = (
            md.narrow(0, 0, n0)?.contiguous()?,
            md.narrow(0, n0, n1)?.contiguous()?,
        );
        let (md0_t, md1_t) = (md0.t()?.contiguous()?, md1.t()?.contiguous()?);
        // scores_ij = log_softmax_j(sim)_ij + log_softmax_i(sim)_ij + logσ(z0_i) + logσ(z1_j)
        //           = 2·sim_ij + a_i + b_j,  a = logσ(z0) − lse_rows(sim), b = logσ(z1) − lse_cols(sim).
        // Row argmax: of sim_ij + b_j/2 over j (a_i is constant along a row; halving and doubling are exact), and
        // the column argmax likewise on simᵀ = m1·m0ᵀ, computed as its own GEMM like kornia's transposed softmax.
        // The matrices are built in row blocks and never whole.
        let dev = Device::Cpu;
        // Pass 1: lse over the columns (rows of simᵀ) → b.
        let mut lse1 = Vec::with_capacity(n1);
        for (s, c) in row_blocks(n1, n0) {
            lse1.extend(row_log_sum_exp(&md1.narrow(0, s, c)?.matmul(&md0_t)?)?);
        }
        let b: Vec<f32> = (0..n1).map(|c| log_sigmoid(z[n0 + c]) - lse1[c]).collect();
        let b_half: Vec<f32> = b.iter().map(|x| 0.5 * x).collect();
        // Pass 2: rows of sim → a, and the row argmax.
        let (mut a, mut arg0, mut max0) = (
            Vec::with_capacity(n0),
            Vec::with_capacity(n0),
            Vec::with_capacity(n0),
        );
        for (s, c) in row_blocks(n0, n1) {
            let blk = md0.narrow(0, s, c)?.matmul(&md1_t)?;
            for (r, (lse, (j, v))) in map_rows(&blk, |row| {
                (kernels::log_sum_exp(row), argmax_biased(row, &b_half))
            })?
            .into_iter()
            .enumerate()
            {
                a.push(log_sigmoid(z[s + r]) - lse);
                arg0.push(j);
                max0.push(v);
            }
        }
        let a_half: Vec<f32> = a.iter().map(|x| 0.5 * x).collect();
        // Pass 3: column argmax.
        let mut arg1 = Vec::with_capacity(n1);
        for (s, c) in row_blocks(n1, n0) {
            let blk = md1.narrow(0, s, c)?.matmul(&md0_t)?;
            arg1.extend(map_rows(&blk, |row| argmax_biased(row, &a_half).0)?);
        }
        if let Some(t) = trace {
            let scores = md0
                .matmul(&md1_t)?
                .affine(2.0, 0.0)?
                .broadcast_add(&Tensor::from_slice(&a, (n0, 1), &dev)?)?
                .broadcast_add(&Tensor::from_slice(&b, (1, n1), &dev)?)?;
            t.scores = Some(scores);
        }
        let mut out = Vec::new();
        for r in 0..n0 {
            let c = arg0[r] as usize;
            if arg1[c] as usize != r {
                continue;
            }
            let score = (2.0 * max0[r] + a[r]).exp();
            if score > options.filter_threshold {
                out.push(Match {
                    index0: ind0[r],
                    index1: ind1[c],
                    score,
                });
            }
        }
        Ok(out)
    }
}

/// Row blocks `(start, len)` over `n` rows of a matrix with `m` columns, about 2 MiB of f32 each: small enough
/// for the allocator to recycle and for the cache, large enough for the GEMM.
pub(super) fn row_blocks(n: usize, m: usize) -> impl Iterator<Item = (usize, usize)> {
    let rows = ((1usize << 19) / m.max(1)).clamp(32, 1024);
    (0..n).step_by(rows).map(move |s| (s, rows.min(n - s)))
}

/// `softmax(q·kᵀ)·v` for `q (n, d)` (already scaled), `k, v (m, d)`, in row blocks of `q`.
pub(super) fn attention(q: &Tensor, k: &Tensor, v: &Tensor) -> candle_core::Result<Tensor> {
    let k_t = k.t()?.contiguous()?;
    let v = v.contiguous()?;
    let (n, m) = (q.dim(0)?, k.dim(0)?);
    let parts = row_blocks(n, m)
        .map(|(s, c)| {
            let sim = q.narrow(0, s, c)?.matmul(&k_t)?;
            let p = match sim.dtype() {
                DType::F32 => {
                    // `sim` is a fresh matmul output that nothing else refers to.
                    sim.inplace_op1(&RowSoftmax)?;
                    sim
                }
                _ => {
                    // The f64 check in the tests.
                    let e = sim.broadcast_sub(&sim.max_keepdim(1)?)?.exp()?;
                    e.broadcast_div(&e.sum_keepdim(1)?)?
                }
            };
            p.matmul(&v)
        })
        .collect::<candle_core::Result<Vec<_>>>()?;
    match parts.len() {
        0 => Tensor::zeros((0, v.dim(1)?), v.dtype(), v.device()),
        1 => Ok(parts.into_iter().next().expect("one block")),
        _ => Tensor::cat(&parts, 0),
    }
}

/// Applies `f` to each row of a 2-D f32 tensor, rows in parallel.
pub(super) fn map_rows<T: Send>(
    t: &Tensor,
    f: impl Fn(&[f32]) -> T + Sync + Send,
) -> candle_core::Result<Vec<T>> {
    let t = t.contiguous()?;
    let (n, m) = t.dims2()?;
    if m == 0 {
        return Ok((0..n).map(|_| f(&[])).collect());
    }
    let (storage, layout) = t.storage_and_layout();
    let candle_core::Storage::Cpu(cpu) = &*storage else {
        candle_core::bail!("LighterGlue runs on the CPU")
    };
    let o = layout.start_offset();
    let v = &cpu.as_slice::<f32>()?[o..o + n * m];
    Ok(v.par_chunks(m).map(f).collect())
}

/// Row softmax of a 2-D f32 tensor (candle-nn's `softmax_last_dim` spends most of its time in libm's scalar
/// `expf`, and on its underflow path for the many very negative logits of peaked attention).
pub(super) struct RowSoftmax;

impl candle_core::InplaceOp1 for RowSoftmax {
    fn name(&self) -> &'static str {
        "lighterglue-row-softmax"
    }

    fn cpu_fwd(
        &self,
        storage: &mut candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<()> {
        let candle_core::CpuStorage::F32(v) = storage else {
            candle_core::bail!("row softmax: f32 only")
        };
        let Some((a, b)) = layout.contiguous_offsets() else {
            candle_core::bail!("row softmax: contiguous input only")
        };
        let m = layout.dims().last().copied().unwrap_or(0);
        if m > 0 {
            v[a..b].par_chunks_mut(m).for_each(kernels::softmax_row);
        }
        Ok(())
    }
}

/// `log Σ_j exp(s_ij)` of each row.
pub(super) fn row_log_sum_exp(s: &Tensor) -> candle_core::Result<Vec<f32>> {
    map_rows(s, kernels::log_sum_exp)
}

/// Index and value of the largest `row_j + bias_j` (first one on ties, like torch).
pub(super) fn argmax_biased(row: &[f32], bias: &[f32]) -> (u32, f32) {
    let mut best = (0u32, f32::NEG_INFINITY);
    for (j, (r, b)) in row.iter().zip(bias).enumerate() {
        let v = r + b;
        if v > best.1 {
            best = (j as u32, v);
        }
    }
    best
}
