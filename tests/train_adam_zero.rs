//! Adam on the GPU skips elements whose gradient and moments are all zero (shaders/adam.wgsl):
//! they must end exactly where the f64 reference leaves them, and elements whose gradient only
//! becomes zero later (moments not zero) must still be updated.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::train::{adam_on_gpu, adam_step, AdamGpu, AdamOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

#[test]
fn zero_gradients_on_zero_moments_match_the_reference() {
    let ctx = context();
    let adam = AdamGpu::new(&ctx).expect("pipeline");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (len, steps) = (48 * 40 + 7, 10);
    let params: Vec<f32> = (0..len).map(|_| rng.gen_range(-2.0..2.0)).collect();
    // Element i: kind 0 never has a gradient (+0 or −0), kind 1 has one until step 5 and
    // zeros after, kind 2 always has one; kinds interleave so that SIMD groups mix them.
    let kind = |i: usize| (i * 7 + i / 5) % 3;
    let grads: Vec<Vec<f32>> = (1..=steps)
        .map(|step| {
            (0..len)
                .map(|i| match kind(i) {
                    0 if i % 2 == 0 => 0.0,
                    0 => -0.0,
                    1 if step > 5 => 0.0,
                    _ => rng.gen_range(-1.0f32..1.0) * 1e-2,
                })
                .collect()
        })
        .collect();
    let lr_at = |_| 1e-2;
    let gpu = adam_on_gpu(&ctx, &adam, &params, &grads, lr_at).expect("gpu run");
    let (mut p, mut m, mut v) = (params.clone(), vec![0.0; len], vec![0.0; len]);
    for (k, g) in grads.iter().enumerate() {
        let step = k as u32 + 1;
        adam_step(
            &mut p,
            g,
            &mut m,
            &mut v,
            step,
            lr_at(step),
            &AdamOptions::default(),
        )
        .expect("cpu step");
    }
    assert_eq!(gpu.non_finite, None);
    for i in 0..len {
        match kind(i) {
            0 => {
                // Untouched, bit for bit, on both sides.
                assert_eq!(gpu.params[i].to_bits(), params[i].to_bits(), "param {i}");
                assert_eq!(p[i].to_bits(), params[i].to_bits(), "cpu param {i}");
                assert_eq!(
                    (gpu.exp_avg[i], gpu.exp_avg_sq[i]),
                    (0.0, 0.0),
                    "moments {i}"
                );
            }
            _ => {
                // Still moving after its gradient stopped (kind 1) or throughout (kind 2).
                // f32 rounds each step at the scale of the values passed through.
                let scale = params[i].abs().max(p[i].abs());
                let err = (gpu.params[i] - p[i]).abs();
                assert!(
                    err <= 1e-6 * scale + 1e-8,
                    "param {i}: gpu {} cpu {}",
                    gpu.params[i],
                    p[i]
                );
                assert!(gpu.params[i] != params[i], "param {i} did not move");
                // m is a signed, decaying sum: its rounding scales with the gradients (1e-2).
                let m_err = (gpu.exp_avg[i] - m[i]).abs() / 1e-2;
                assert!(m_err < 1e-6, "m {i}: gpu {} cpu {}", gpu.exp_avg[i], m[i]);
            }
        }
    }
}
