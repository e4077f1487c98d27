use super::*;

fn weights_path() -> PathBuf {
    let dir = crate::features::weights::weights_dir();
    crate::features::weights::weights_file(&dir, crate::features::weights::LIGHTERGLUE_FILE)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn model_f64(m: &LighterGlue) -> LighterGlue {
    let c = |t: &Tensor| t.to_dtype(DType::F64).unwrap();
    let l = |l: &Linear| Linear {
        w_t: c(&l.w_t),
        b: c(&l.b),
    };
    let f = |f: &Ffn| Ffn {
        l1_w_t: c(&f.l1_w_t),
        norm: f.norm.clone(),
        l2: l(&f.l2),
    };
    LighterGlue {
        input_proj: l(&m.input_proj),
        wr_t: c(&m.wr_t),
        self_blocks: m
            .self_blocks
            .iter()
            .map(|b| SelfBlock {
                qkv: l(&b.qkv),
                out: l(&b.out),
                ffn: f(&b.ffn),
            })
            .collect(),
        cross_blocks: m
            .cross_blocks
            .iter()
            .map(|b| CrossBlock {
                qkv: l(&b.qkv),
                out: l(&b.out),
                ffn: f(&b.ffn),
            })
            .collect(),
        assignment: m
            .assignment
            .iter()
            .map(|a| Assignment {
                final_proj: l(&a.final_proj),
                matchability: l(&a.matchability),
            })
            .collect(),
    }
}

fn model() -> LighterGlue {
    LighterGlue::load(&weights_path()).expect("load LighterGlue weights")
}

const FIXTURE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/xfeat-reference");

/// (width, height) from a PNG's IHDR.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    assert_eq!(&bytes[1..4], b"PNG", "{} is not a PNG", path.display());
    let be = |o: usize| u32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    (be(16), be(20))
}

struct Reference {
    kpts: [Vec<[f32; 2]>; 2],
    desc: [Vec<f32>; 2],
    size: [(u32, u32); 2],
    matches: Vec<(u32, u32)>,
    scores: Vec<f32>,
}

fn reference() -> Reference {
    let path = Path::new(FIXTURE_DIR).join("reference.safetensors");
    let t = candle_core::safetensors::load(&path, &Device::Cpu)
        .unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let get = |k: &str| {
        t.get(k)
            .unwrap_or_else(|| panic!("{} has no tensor {k}", path.display()))
            .clone()
    };
    let kp = |k: &str| -> Vec<[f32; 2]> {
        get(k)
            .to_dtype(DType::F32)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap()
            .into_iter()
            .map(|r| [r[0], r[1]])
            .collect()
    };
    let de = |k: &str| -> Vec<f32> {
        get(k)
            .to_dtype(DType::F32)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    };
    let matches = get("lighterglue.matches")
        .to_dtype(DType::I64)
        .unwrap()
        .to_vec2::<i64>()
        .unwrap()
        .into_iter()
        .map(|r| (r[0] as u32, r[1] as u32))
        .collect();
    Reference {
        kpts: [kp("a.keypoints"), kp("b.keypoints")],
        desc: [de("a.descriptors"), de("b.descriptors")],
        size: [
            png_size(&Path::new(FIXTURE_DIR).join("a.png")),
            png_size(&Path::new(FIXTURE_DIR).join("b.png")),
        ],
        matches,
        scores: de("lighterglue.scores"),
    }
}

#[test]
fn matches_reference() {
    let lg = model();
    let r = reference();
    let m = lg
        .match_pair(
            &r.kpts[0],
            &r.desc[0],
            r.size[0],
            &r.kpts[1],
            &r.desc[1],
            r.size[1],
            &LighterGlueOptions::default(),
        )
        .unwrap();
    let ours: HashMap<(u32, u32), f32> =
        m.iter().map(|m| ((m.index0, m.index1), m.score)).collect();
    let mut same = 0;
    let mut max_dscore = 0f32;
    for (pair, s) in r.matches.iter().zip(&r.scores) {
        if let Some(o) = ours.get(pair) {
            same += 1;
            max_dscore = max_dscore.max((o - s).abs());
        }
    }
    let extra = m.len() - same;
    let nref = r.matches.len();
    eprintln!(
        "reference {nref} matches, ours {}, identical {same}, extra {extra}, max |Δscore| {max_dscore:e}",
        m.len()
    );
    assert!(nref > 100, "reference has only {nref} matches");
    assert!(
        same as f64 >= 0.98 * nref as f64,
        "{same} of {nref} reference matches found"
    );
    assert!(extra as f64 <= 0.02 * nref as f64, "{extra} extra matches");
    assert!(max_dscore <= 1e-3, "score difference {max_dscore}");
    assert!(m.windows(2).all(|w| w[0].index0 < w[1].index0));
}

#[test]
fn swapped_images_give_swapped_matches() {
    let lg = model();
    let r = reference();
    let o = LighterGlueOptions::default();
    let ab = lg
        .match_pair(
            &r.kpts[0], &r.desc[0], r.size[0], &r.kpts[1], &r.desc[1], r.size[1], &o,
        )
        .unwrap();
    let ba = lg
        .match_pair(
            &r.kpts[1], &r.desc[1], r.size[1], &r.kpts[0], &r.desc[0], r.size[0], &o,
        )
        .unwrap();
    let ab: std::collections::HashSet<(u32, u32)> =
        ab.iter().map(|m| (m.index0, m.index1)).collect();
    let ba: std::collections::HashSet<(u32, u32)> =
        ba.iter().map(|m| (m.index1, m.index0)).collect();
    let common = ab.intersection(&ba).count();
    eprintln!(
        "a→b {} matches, b→a {}, common {common}",
        ab.len(),
        ba.len()
    );
    assert!(common as f64 >= 0.95 * ab.len().max(ba.len()) as f64);
}

#[test]
fn zero_and_one_keypoint() {
    let lg = model();
    let o = LighterGlueOptions::default();
    let mut d = vec![0f32; INPUT_DIM];
    d[0] = 1.0;
    let k = [[10.0f32, 20.0]];
    let many_k: Vec<[f32; 2]> = (0..50).map(|i| [i as f32 * 7.0, i as f32 * 5.0]).collect();
    let many_d: Vec<f32> = (0..50 * INPUT_DIM)
        .map(|i| {
            if i % INPUT_DIM == (i / INPUT_DIM) % INPUT_DIM {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let s = (640, 480);
    assert!(lg
        .match_pair(&[], &[], s, &[], &[], s, &o)
        .unwrap()
        .is_empty());
    assert!(lg
        .match_pair(&[], &[], s, &k, &d, s, &o)
        .unwrap()
        .is_empty());
    assert!(lg
        .match_pair(&many_k, &many_d, s, &[], &[], s, &o)
        .unwrap()
        .is_empty());
    // One keypoint on either side: runs, at most one match, no error.
    let m = lg.match_pair(&k, &d, s, &k, &d, s, &o).unwrap();
    assert!(m.len() <= 1);
    let m = lg.match_pair(&k, &d, s, &many_k, &many_d, s, &o).unwrap();
    assert!(m.len() <= 1);
    let no_prune = LighterGlueOptions {
        width_confidence: -1.0,
        ..o
    };
    let m = lg
        .match_pair(&many_k, &many_d, s, &k, &d, s, &no_prune)
        .unwrap();
    assert!(m.len() <= 1);
    // Bad inputs are errors, not panics.
    assert!(lg.match_pair(&k, &d[..10], s, &k, &d, s, &o).is_err());
    assert!(matches!(
        lg.match_pair(&[[700.0, 0.0]], &d, s, &k, &d, s, &o),
        Err(LighterGlueError::KeypointOutOfRange { .. })
    ));
}

#[test]
fn missing_weights_file_names_path() {
    let p = Path::new("/nonexistent/dir/xfeat-lighterglue.pt");
    let e = LighterGlue::load(p).unwrap_err();
    assert!(matches!(e, LighterGlueError::MissingFile(_)));
    assert!(
        e.to_string()
            .contains("/nonexistent/dir/xfeat-lighterglue.pt"),
        "{e}"
    );
}

#[test]
fn missing_or_misshaped_tensor_is_named() {
    let path = weights_path();
    let tensors: HashMap<String, Tensor> = candle_core::pickle::read_all(&path)
        .unwrap()
        .into_iter()
        .map(|(k, t)| (canonical_name(&k), t))
        .collect();
    let mut m = tensors.clone();
    m.remove("transformers.3.cross_attn.to_v.bias");
    let e = LighterGlue::from_tensors(m, &path).unwrap_err().to_string();
    assert!(e.contains("transformers.3.cross_attn.to_v.bias"), "{e}");
    let mut m = tensors;
    m.insert(
        "posenc.Wr.weight".into(),
        Tensor::zeros((2, 48), DType::F32, &Device::Cpu).unwrap(),
    );
    let e = LighterGlue::from_tensors(m, &path).unwrap_err().to_string();
    assert!(
        e.contains("posenc.Wr.weight") && e.contains("[48, 2]"),
        "{e}"
    );
}

#[test]
fn old_key_names_are_renamed() {
    assert_eq!(
        canonical_name("matcher.self_attn.3.Wqkv.weight"),
        "transformers.3.self_attn.Wqkv.weight"
    );
    assert_eq!(
        canonical_name("cross_attn.0.to_qk.bias"),
        "transformers.0.cross_attn.to_qk.bias"
    );
    assert_eq!(
        canonical_name("matcher.transformers.1.self_attn.ffn.0.weight"),
        "transformers.1.self_attn.ffn.0.weight"
    );
}

/// Layer-by-layer comparison with the PyTorch debug dump of `scripts/xfeat_reference_dump.py`
/// (`/tmp/xfeat-ref/debug.safetensors`, or `GLOMESH_XFEAT_DEBUG`), which lives outside the repository.
#[test]
#[ignore = "needs the debug dump of scripts/xfeat_reference_dump.py"]
fn debug_states_match_reference() {
    let path = std::env::var_os("GLOMESH_XFEAT_DEBUG")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/xfeat-ref/debug.safetensors"));
    let dbg = candle_core::safetensors::load(&path, &Device::Cpu)
        .unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let get = |k: &str| -> Tensor {
        dbg.get(&format!("lighterglue.{k}"))
            .unwrap_or_else(|| panic!("no lighterglue.{k} in {}", path.display()))
            .clone()
    };
    let max_abs = |a: &Tensor, b: &Tensor| -> f32 {
        let b = b.reshape(a.shape()).unwrap();
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    };
    let ind = |k: &str| -> Vec<u32> {
        get(k)
            .to_dtype(DType::I64)
            .unwrap()
            .to_vec1::<i64>()
            .unwrap()
            .into_iter()
            .map(|v| v as u32)
            .collect()
    };
    let lg = model();
    let r = reference();
    let mut t = Trace::default();
    let m = lg
        .run(
            [&r.kpts[0], &r.kpts[1]],
            [&r.desc[0], &r.desc[1]],
            r.size,
            &LighterGlueOptions::default(),
            Some(&mut t),
        )
        .unwrap();
    for (i, (d0, d1)) in t.desc.iter().enumerate() {
        let e0 = max_abs(d0, &get(&format!("layer{i}.desc0")));
        let e1 = max_abs(d1, &get(&format!("layer{i}.desc1")));
        let mut line = format!(
            "layer {i}: n {} {}, max |Δdesc| {e0:.2e} {e1:.2e}",
            d0.dim(0).unwrap(),
            d1.dim(0).unwrap()
        );
        if i < N_LAYERS - 1 {
            let p = &t.matchability[i];
            let n0 = d0.dim(0).unwrap();
            let r0 = get(&format!("layer{i}.matchability0"))
                .to_vec1::<f32>()
                .unwrap();
            let r1 = get(&format!("layer{i}.matchability1"))
                .to_vec1::<f32>()
                .unwrap();
            let dm = p
                .iter()
                .zip(r0.iter().chain(&r1))
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            let (k0, k1) = &t.kept[i];
            let same = *k0 == ind(&format!("layer{}.ind0", i + 1))
                && *k1 == ind(&format!("layer{}.ind1", i + 1));
            let margin = p
                .iter()
                .map(|v| (v - 0.05).abs())
                .fold(f32::INFINITY, f32::min);
            line += &format!(", max |Δmatchability| {dm:.2e}, kept {} {} same as reference: {same}, closest to 0.05: {margin:.2e}", k0.len(), k1.len());
            let _ = n0;
            assert!(same, "layer {i}: pruned sets differ");
        }
        eprintln!("{line}");
    }
    let full = get("scores");
    let (_, a, b) = full.dims3().unwrap();
    let inner = full
        .squeeze(0)
        .unwrap()
        .narrow(0, 0, a - 1)
        .unwrap()
        .narrow(1, 0, b - 1)
        .unwrap();
    let ds = max_abs(t.scores.as_ref().unwrap(), &inner);
    eprintln!("log assignment max |Δ| {ds:.2e}; {} matches", m.len());
    // Without pruning (width_confidence −1).
    let no_prune = LighterGlueOptions {
        width_confidence: -1.0,
        ..LighterGlueOptions::default()
    };
    let m = lg
        .match_pair(
            &r.kpts[0], &r.desc[0], r.size[0], &r.kpts[1], &r.desc[1], r.size[1], &no_prune,
        )
        .unwrap();
    let reference: Vec<(u32, u32)> = dbg["lighterglue_nopruning.matches"]
        .to_vec2::<i64>()
        .unwrap()
        .into_iter()
        .map(|r| (r[0] as u32, r[1] as u32))
        .collect();
    let rs = dbg["lighterglue_nopruning.scores"]
        .to_vec1::<f32>()
        .unwrap();
    let ours: HashMap<(u32, u32), f32> =
        m.iter().map(|m| ((m.index0, m.index1), m.score)).collect();
    let same: Vec<f32> = reference
        .iter()
        .zip(&rs)
        .filter_map(|(p, s)| ours.get(p).map(|o| (o - s).abs()))
        .collect();
    eprintln!(
        "no pruning: reference {} matches, ours {}, identical {}, max |Δscore| {:.2e}",
        reference.len(),
        m.len(),
        same.len(),
        same.iter().copied().fold(0f32, f32::max)
    );
    assert!(same.len() as f64 >= 0.98 * reference.len() as f64);
}

#[test]
#[ignore = "needs the debug dump of scripts/xfeat_reference_dump.py"]
fn debug_single_layers() {
    let path = PathBuf::from("/tmp/xfeat-ref/debug.safetensors");
    let dbg = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
    let get = |k: &str| -> Tensor { dbg[&format!("lighterglue.{k}")].clone() };
    let lg = model();
    let enc = get("encoding0")
        .squeeze(1)
        .unwrap()
        .squeeze(1)
        .unwrap()
        .squeeze(1)
        .unwrap();
    let enc1 = get("encoding1")
        .squeeze(1)
        .unwrap()
        .squeeze(1)
        .unwrap()
        .squeeze(1)
        .unwrap();
    let ind = |k: &str| -> Tensor { get(k).to_dtype(DType::U32).unwrap() };
    for i in 0..N_LAYERS {
        let d0 = get(&format!("layer{i}.desc0_in")).squeeze(0).unwrap();
        let d1 = get(&format!("layer{i}.desc1_in")).squeeze(0).unwrap();
        let (n0, n1) = (d0.dim(0).unwrap(), d1.dim(0).unwrap());
        let i0 = ind(&format!("layer{i}.ind0"));
        let i1 = ind(&format!("layer{i}.ind1"));
        let e0 = enc.index_select(&i0, 1).unwrap();
        let e1 = enc1.index_select(&i1, 1).unwrap();
        let cos = Tensor::cat(&[e0.get(0).unwrap(), e1.get(0).unwrap()], 0).unwrap();
        let sin = Tensor::cat(&[e0.get(1).unwrap(), e1.get(1).unwrap()], 0).unwrap();
        let x = Tensor::cat(&[&d0, &d1], 0).unwrap();
        let x = lg.self_block(i, &x, &cos, &sin, n0, n1).unwrap();
        let x = lg.cross_block(i, &x, n0, n1).unwrap();
        let r = Tensor::cat(
            &[
                get(&format!("layer{i}.desc0")).squeeze(0).unwrap(),
                get(&format!("layer{i}.desc1")).squeeze(0).unwrap(),
            ],
            0,
        )
        .unwrap();
        let d = (&x - &r)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let mag = r
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let rms = r
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap()
            .sqrt()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        eprintln!("layer {i} alone: max |Δ| {d:.2e}, max |ref| {mag:.1}, rms {rms:.2}");
        let lg64 = model_f64(&lg);
        let c = |t: &Tensor| t.to_dtype(DType::F64).unwrap();
        let x64 = lg64
            .self_block(
                i,
                &c(&Tensor::cat(&[&d0, &d1], 0).unwrap()),
                &c(&cos),
                &c(&sin),
                n0,
                n1,
            )
            .unwrap();
        let x64 = lg64.cross_block(i, &x64, n0, n1).unwrap();
        let d64 = (&x64 - c(&r))
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap();
        let d32 = (&x64 - c(&x))
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap();
        eprintln!("   f64 port vs torch f32: {d64:.2e}; f64 port vs f32 port: {d32:.2e}");
    }
}

/// Time of one `match_pair` (run with `--release -- --ignored --nocapture timing`): the fixture pair
/// (1024 × 1024 real XFeat features), 2048 × 2048 real features (both fixture images' features in one frame,
/// in swapped order on the other side), and synthetic random features without pruning (the worst case).
#[test]
#[ignore = "timing, prints only"]
fn timing() {
    let lg = model();
    let r = reference();
    let o = LighterGlueOptions::default();
    let best = |f: &dyn Fn() -> usize| {
        let mut b = f64::MAX;
        let mut m = 0;
        for _ in 0..3 {
            let t = std::time::Instant::now();
            m = f();
            b = b.min(t.elapsed().as_secs_f64() * 1e3);
        }
        (b, m)
    };
    let (t, m) = best(&|| {
        let (k, d) = (&r.kpts, &r.desc);
        lg.match_pair(&k[0], &d[0], r.size[0], &k[1], &d[1], r.size[1], &o)
            .unwrap()
            .len()
    });
    eprintln!("fixture 1024 x 1024: {t:.0} ms, {m} matches");
    let k0: Vec<_> = r.kpts[0].iter().chain(&r.kpts[1]).copied().collect();
    let d0: Vec<_> = r.desc[0].iter().chain(&r.desc[1]).copied().collect();
    let k1: Vec<_> = r.kpts[1].iter().chain(&r.kpts[0]).copied().collect();
    let d1: Vec<_> = r.desc[1].iter().chain(&r.desc[0]).copied().collect();
    let s = (512, 384);
    let (t, m) = best(&|| lg.match_pair(&k0, &d0, s, &k1, &d1, s, &o).unwrap().len());
    eprintln!("fixture features 2048 x 2048: {t:.0} ms, {m} matches");
    let no_prune = LighterGlueOptions {
        width_confidence: -1.0,
        ..o
    };
    for n in [1024usize, 2048, 4096] {
        let (k0, d0) = synthetic(n, 1);
        let (k1, d1) = synthetic(n, 2);
        let s = (640, 480);
        let (t, _) = best(&|| {
            lg.match_pair(&k0, &d0, s, &k1, &d1, s, &no_prune)
                .unwrap()
                .len()
        });
        eprintln!("synthetic {n} x {n}, no pruning: {t:.0} ms");
    }
}

/// Pseudo-random keypoints in 640×480 and unit descriptors (a small LCG, no dependency).
fn synthetic(n: usize, seed: u64) -> (Vec<[f32; 2]>, Vec<f32>) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32) / (1u64 << 24) as f32
    };
    let k = (0..n).map(|_| [next() * 639.0, next() * 479.0]).collect();
    let mut d = Vec::with_capacity(n * INPUT_DIM);
    for _ in 0..n {
        let v: Vec<f32> = (0..INPUT_DIM).map(|_| next() - 0.5).collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        d.extend(v.iter().map(|x| x / norm));
    }
    (k, d)
}
