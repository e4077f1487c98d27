//! The MCMC per-step kernels (regularizer gradients, mean noise) on the GPU against their CPU
//! twins, and the draws against a standard normal.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::splat::gpu::layout::{SceneArrays, SceneBuffers};
use glomesh::train::mcmc::{add_regularizer_grads, inject_position_noise, McmcOptions};
use glomesh::train::mcmc_gpu::{normal_sample, McmcKernels, NoiseDraw};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

/// Random Gaussians; a third nearly transparent so that the noise gate opens for them.
fn random_scene(n: usize, seed: u64) -> SceneArrays {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = SceneArrays::default();
    for i in 0..n {
        s.means.extend((0..3).map(|_| rng.gen_range(-1.0f32..1.0)));
        s.log_scales
            .extend((0..3).map(|_| rng.gen_range(-5.0f32..-1.0)));
        s.quats.extend((0..4).map(|_| rng.gen_range(-1.0f32..1.0)));
        let logit = if i % 3 == 0 {
            rng.gen_range(-9.0f32..-5.0)
        } else {
            rng.gen_range(-3.0f32..3.0)
        };
        s.opacity_logits.push(logit);
        s.sh.extend((0..48).map(|_| 0.0f32));
    }
    s
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn regularizer_grads_match_cpu() {
    let ctx = context();
    let kernels = McmcKernels::new(&ctx).expect("pipelines");
    let scene = random_scene(1000, 1);
    let mut grads_cpu = random_scene(1000, 2);
    let grads_start = grads_cpu.clone();
    let options = McmcOptions::default();
    let scene_gpu = SceneBuffers::upload(&ctx, "scene", &scene);
    let grads_gpu = SceneBuffers::upload(&ctx, "grads", &grads_cpu);
    let mut encoder = ctx.encoder("test");
    kernels.encode_regularizer_grads(&ctx, &mut encoder, &scene_gpu, &grads_gpu, &options);
    ctx.submit_and_wait(encoder).expect("submit");
    let got = grads_gpu.download(&ctx).expect("download");
    add_regularizer_grads(&scene, &mut grads_cpu, &options).expect("cpu regularizers");
    assert!(max_abs_diff(&got.opacity_logits, &grads_cpu.opacity_logits) < 1e-6);
    assert!(max_abs_diff(&got.log_scales, &grads_cpu.log_scales) < 1e-6);
    // The regularizers really moved the gradients (by λ/N-sized amounts).
    assert!(max_abs_diff(&got.opacity_logits, &grads_start.opacity_logits) > 1e-7);
    assert_eq!(got.means, grads_start.means, "means' gradients untouched");
}

#[test]
fn mean_noise_matches_cpu_and_only_moves_transparent_gaussians() {
    let ctx = context();
    let kernels = McmcKernels::new(&ctx).expect("pipelines");
    let scene = random_scene(3000, 3);
    let options = McmcOptions::default();
    let draw = NoiseDraw {
        seed: 7,
        step: 42,
        lr_means: 1.6e-4,
    };
    let scene_gpu = SceneBuffers::upload(&ctx, "scene", &scene);
    let grads_gpu = SceneBuffers::zeroed(&ctx, "grads", 3000);
    let mut encoder = ctx.encoder("test");
    kernels.encode_perturb_means(&ctx, &mut encoder, &scene_gpu, &grads_gpu, draw, &options);
    ctx.submit_and_wait(encoder).expect("submit");
    let got = scene_gpu.download(&ctx).expect("download");
    let mut expected = scene.clone();
    inject_position_noise(&mut expected, draw, &options).expect("cpu noise");
    let mut moved_transparent = 0;
    for i in 0..3000 {
        let step: f32 = (0..3)
            .map(|k| (got.means[3 * i + k] - scene.means[3 * i + k]).abs())
            .fold(0.0, f32::max);
        let err: f32 = (0..3)
            .map(|k| (got.means[3 * i + k] - expected.means[3 * i + k]).abs())
            .fold(0.0, f32::max);
        let cpu_step: f32 = (0..3)
            .map(|k| (expected.means[3 * i + k] - scene.means[3 * i + k]).abs())
            .fold(0.0, f32::max);
        assert!(
            err <= 1e-6 + 1e-3 * cpu_step,
            "Gaussian {i}: GPU {step} vs CPU {cpu_step}"
        );
        if i % 3 == 0 && step > 1e-6 {
            moved_transparent += 1;
        }
        if i % 3 != 0 {
            let o = 1.0 / (1.0 + (-scene.opacity_logits[i] as f64).exp());
            if o > 0.3 {
                assert!(step < 1e-6, "opaque Gaussian {i} (o = {o}) moved by {step}");
            }
        }
    }
    assert!(
        moved_transparent > 900,
        "{moved_transparent} of 1000 transparent moved"
    );
}

#[test]
fn draws_are_standard_normal_and_differ_per_step() {
    let n = 200_000u32;
    let draws: Vec<f64> = (0..n).map(|e| normal_sample(5, 9, e)).collect();
    let mean = draws.iter().sum::<f64>() / n as f64;
    let var = draws.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n as f64;
    // Standard errors: 1/√n ≈ 0.0022 for the mean, ≈ 0.0032 for the variance.
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.015, "variance {var}");
    let within_one = draws.iter().filter(|d| d.abs() < 1.0).count() as f64 / n as f64;
    assert!(
        (within_one - 0.6827).abs() < 0.005,
        "P(|x|<1) = {within_one}"
    );
    assert_ne!(normal_sample(5, 9, 0), normal_sample(5, 10, 0));
    assert_ne!(normal_sample(5, 9, 0), normal_sample(6, 9, 0));
}
