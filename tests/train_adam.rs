//! Adam on the GPU against the f64 reference over several steps, its non-finite gradient
//! report, and dispatch splitting.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::train::{
    adam_on_gpu, adam_step, AdamGpu, AdamOptions, AdamState, AdamStep, LearningRates, NonFinite,
    TrainError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

/// Gradients over several magnitudes (the means' are ~1e-6, SH's ~1e-2), signs mixed.
fn random_grads(len: usize, steps: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f32>> {
    (0..steps)
        .map(|_| {
            (0..len)
                .map(|_| rng.gen_range(-1.0f32..1.0) * 10f32.powi(rng.gen_range(-6..1)))
                .collect()
        })
        .collect()
}

struct Cpu {
    params: Vec<f32>,
    m: Vec<f32>,
    v: Vec<f32>,
}

fn run_cpu(params: &[f32], grads: &[Vec<f32>], lr_at: impl Fn(u32) -> f64) -> Cpu {
    let mut cpu = Cpu {
        params: params.to_vec(),
        m: vec![0.0; params.len()],
        v: vec![0.0; params.len()],
    };
    for (k, g) in grads.iter().enumerate() {
        let step = k as u32 + 1;
        adam_step(
            &mut cpu.params,
            g,
            &mut cpu.m,
            &mut cpu.v,
            step,
            lr_at(step),
            &AdamOptions::default(),
        )
        .expect("cpu step");
    }
    cpu
}

/// Largest `|gpu − cpu| / |cpu|` over entries with `|cpu| > floor`, and largest `|gpu − cpu|`
/// over the rest.
fn rel_err(gpu: &[f32], cpu: &[f32], floor: f32) -> (f64, f64) {
    let mut rel: f64 = 0.0;
    let mut abs: f64 = 0.0;
    for (g, c) in gpu.iter().zip(cpu) {
        let d = f64::from((g - c).abs());
        if c.abs() > floor {
            rel = rel.max(d / f64::from(c.abs()));
        } else {
            abs = abs.max(d);
        }
    }
    (rel, abs)
}

#[test]
fn gpu_adam_matches_reference_over_steps() {
    let ctx = context();
    let adam = AdamGpu::new(&ctx).expect("pipeline");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let len = 256 * 7 + 37;
    let params: Vec<f32> = (0..len).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let grads = random_grads(len, 12, &mut rng);
    // The means' decaying schedule, large enough (extent 100) for the updates to show in f32.
    let rates = LearningRates::for_scene_extent(100.0);
    let lr_at = |step: u32| rates.means.lr_at(step * 2000);
    let gpu = adam_on_gpu(&ctx, &adam, &params, &grads, lr_at).expect("gpu run");
    let cpu = run_cpu(&params, &grads, lr_at);
    assert_eq!(gpu.non_finite, None);
    let moved = params
        .iter()
        .zip(&cpu.params)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        moved > len * 9 / 10,
        "only {moved} of {len} parameters moved"
    );
    let (p_rel, p_abs) = rel_err(&gpu.params, &cpu.params, 1e-3);
    let (v_rel, _) = rel_err(&gpu.exp_avg_sq, &cpu.v, 0.0);
    // m is a signed sum that may cancel to ~0: measure its error against the same sum of
    // |g| (the scale its rounding errors have), i.e. the reference run on |g|.
    let abs_grads: Vec<Vec<f32>> = grads
        .iter()
        .map(|g| g.iter().map(|x| x.abs()).collect())
        .collect();
    let m_scale = run_cpu(&params, &abs_grads, lr_at).m;
    let m_rel = gpu
        .exp_avg
        .iter()
        .zip(&cpu.m)
        .zip(&m_scale)
        .map(|((g, c), s)| f64::from((g - c).abs()) / f64::from(*s))
        .fold(0.0f64, f64::max);
    println!(
        "params rel {p_rel:.2e} (abs {p_abs:.2e} below 1e-3), m rel (to Σ|g| weights) \
         {m_rel:.2e}, v rel {v_rel:.2e}"
    );
    assert!(p_rel < 1e-6 && p_abs < 1e-9, "params {p_rel:e} {p_abs:e}");
    assert!(m_rel < 1e-6, "m {m_rel:e}");
    assert!(v_rel < 1e-6, "v {v_rel:e}");
}

/// Dispatches split at 256 elements give the same bits as one dispatch, flags index included.
#[test]
fn split_dispatches_agree_with_one() {
    let ctx = context();
    let whole = AdamGpu::new(&ctx).expect("pipeline");
    let mut split = AdamGpu::new(&ctx).expect("pipeline");
    split.set_max_chunk_len(256);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let len = 1000;
    let params: Vec<f32> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut grads = random_grads(len, 3, &mut rng);
    grads[1][700] = f32::INFINITY;
    let a = adam_on_gpu(&ctx, &whole, &params, &grads, |_| 1e-3).unwrap();
    let b = adam_on_gpu(&ctx, &split, &params, &grads, |_| 1e-3).unwrap();
    // By the bits: element 700 is NaN in both.
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.params), bits(&b.params));
    assert_eq!(bits(&a.exp_avg), bits(&b.exp_avg));
    assert_eq!(bits(&a.exp_avg_sq), bits(&b.exp_avg_sq));
    assert!(b.params[700].is_nan());
    assert_eq!(a.non_finite, b.non_finite);
    assert_eq!(
        b.non_finite,
        Some(NonFinite {
            count: 1,
            first_step: 2,
            first_index: 700
        })
    );
}

#[test]
fn non_finite_gradients_are_reported_with_step_and_index() {
    let ctx = context();
    let adam = AdamGpu::new(&ctx).expect("pipeline");
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let len = 5000;
    let params: Vec<f32> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut grads = random_grads(len, 6, &mut rng);
    // Step 3 (index 2): NaN at 4321 and −∞ at 123; step 5: NaN at 7 (earlier index, later step).
    grads[2][4321] = f32::NAN;
    grads[2][123] = f32::NEG_INFINITY;
    grads[4][7] = f32::NAN;
    let run = adam_on_gpu(&ctx, &adam, &params, &grads, |_| 1e-2).expect("gpu run");
    assert_eq!(
        run.non_finite,
        Some(NonFinite {
            count: 3,
            first_step: 3,
            first_index: 123
        })
    );
    // Not skipped: the NaN reached the parameter, as in torch.
    assert!(run.params[4321].is_nan());
    assert!(run.params[1000].is_finite());

    // The flags persist across submissions until cleared, and clear to "none".
    let state = AdamState::new(&ctx, len as u32);
    let params_buf = ctx.storage_buffer_from_slice("p", &params, wgpu::BufferUsages::empty());
    let grads_buf = ctx.storage_buffer_from_slice("g", &grads[2], wgpu::BufferUsages::empty());
    let mut encoder = ctx.encoder("step 9");
    adam.encode_step(
        &ctx,
        &mut encoder,
        &params_buf,
        &grads_buf,
        &state,
        AdamStep { step: 9, lr: 1e-3 },
    )
    .unwrap();
    ctx.submit_and_wait(encoder).unwrap();
    let report = state.read_non_finite(&ctx).unwrap();
    assert_eq!(
        report,
        Some(NonFinite {
            count: 2,
            first_step: 9,
            first_index: 123
        })
    );
    let mut encoder = ctx.encoder("clear");
    state.clear_flags(&mut encoder);
    ctx.submit_and_wait(encoder).unwrap();
    assert_eq!(state.read_non_finite(&ctx).unwrap(), None);
}

#[test]
fn bad_arguments_are_errors() {
    let ctx = context();
    let adam = AdamGpu::new(&ctx).expect("pipeline");
    let state = AdamState::new(&ctx, 100);
    let small = ctx.storage_buffer_zeroed("small", 396, wgpu::BufferUsages::empty());
    let right = ctx.storage_buffer_zeroed("right", 400, wgpu::BufferUsages::empty());
    let mut encoder = ctx.encoder("bad");
    let step = AdamStep { step: 1, lr: 1e-3 };
    assert!(matches!(
        adam.encode_step(&ctx, &mut encoder, &right, &small, &state, step),
        Err(TrainError::BufferTooSmall { which: "grads", .. })
    ));
    assert!(matches!(
        adam.encode_step(
            &ctx,
            &mut encoder,
            &right,
            &right,
            &state,
            AdamStep { step: 0, lr: 1e-3 }
        ),
        Err(TrainError::StepZero)
    ));
    assert!(matches!(
        adam.encode_step(&ctx, &mut encoder, &right, &right, &state, step),
        Err(TrainError::AliasedBuffers { .. })
    ));
    assert!(matches!(
        adam_on_gpu(&ctx, &adam, &[0.0; 4], &[vec![0.0; 3]], |_| 1e-3),
        Err(TrainError::LengthMismatch { which: "grads", .. })
    ));
}

/// The SH buffer's split: the first 3 of every 48 at one rate, the rest at another.
#[test]
fn split_learning_rates_match_the_cpu_per_element() {
    let ctx = context();
    let adam = AdamGpu::new(&ctx).expect("pipelines");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let len = 48 * 37;
    let params: Vec<f32> = (0..len).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    let grads = random_grads(len, 4, &mut rng);
    let (lr_dc, lr_rest) = (2.5e-3, 2.5e-3 / 20.0);
    let none = wgpu::BufferUsages::empty();
    let p_gpu = ctx.storage_buffer_from_slice("p", &params, none);
    let state = AdamState::new(&ctx, len as u32);
    for (t, g) in grads.iter().enumerate() {
        let g_gpu = ctx.storage_buffer_from_slice("g", g, none);
        let mut encoder = ctx.encoder("split");
        let step = AdamStep {
            step: t as u32 + 1,
            lr: lr_dc,
        };
        let split = glomesh::train::LrSplit {
            period: 48,
            head: 3,
            tail_lr: lr_rest,
        };
        adam.encode_step_split(&ctx, &mut encoder, &p_gpu, &g_gpu, &state, step, split)
            .expect("encode");
        ctx.submit_and_wait(encoder).expect("submit");
    }
    let got: Vec<f32> = ctx.read_buffer(&p_gpu, len as u64).expect("read");
    let mut cpu = params.clone();
    let (mut m, mut v) = (vec![0.0f32; len], vec![0.0f32; len]);
    for (t, g) in grads.iter().enumerate() {
        for i in 0..len {
            let lr = if i % 48 < 3 { lr_dc } else { lr_rest };
            adam_step(
                &mut cpu[i..i + 1],
                &g[i..i + 1],
                &mut m[i..i + 1],
                &mut v[i..i + 1],
                t as u32 + 1,
                lr,
                &AdamOptions::default(),
            )
            .expect("cpu step");
        }
    }
    for i in 0..len {
        let moved = (cpu[i] - params[i]).abs();
        assert!(
            (got[i] - cpu[i]).abs() <= 1e-5 * moved + 2.5e-7 * cpu[i].abs(), // 2 ulp of the value
            "element {i}: GPU {} CPU {} (start {})",
            got[i],
            cpu[i],
            params[i]
        );
    }
    // The two rates really differ: DC elements moved up to 20× further.
    let moved = |i: usize| (cpu[i] - params[i]).abs();
    let dc: f32 = (0..len)
        .filter(|i| i % 48 < 3)
        .map(moved)
        .fold(0.0, f32::max);
    let rest: f32 = (0..len)
        .filter(|i| i % 48 >= 3)
        .map(moved)
        .fold(0.0, f32::max);
    assert!(dc > 5.0 * rest, "dc {dc} rest {rest}");
}
