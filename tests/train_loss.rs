//! The photometric loss: the f64 reference against finite differences and closed forms, and the
//! GPU kernels against the reference on odd image sizes (including images smaller than the
//! 11×11 window).

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::train::loss::gaussian_window;
use glomesh::train::{
    photometric_loss, photometric_loss_on_gpu, photometric_loss_with_options, psnr, ssim, ssim_map,
    LossOptions, PhotometricLoss, TrainError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

fn random_image(pixels: usize, rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
    (0..pixels)
        .map(|_| [rng.gen(), rng.gen(), rng.gen()])
        .collect()
}

/// A rendered-like image: the target plus noise, clamped to [0, 1] (SSIM near 1, not ~0).
fn noisy_copy(target: &[[f64; 3]], amplitude: f64, rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
    target
        .iter()
        .map(|px| px.map(|v| (v + amplitude * rng.gen_range(-1.0..1.0)).clamp(0.0, 1.0)))
        .collect()
}

#[test]
fn reference_gradient_matches_finite_differences() {
    let (width, height) = (13, 9);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let target = random_image(width * height, &mut rng);
    let rendered = noisy_copy(&target, 0.3, &mut rng);
    for lambda in [0.2, 1.0] {
        let (_, grad) = photometric_loss(&rendered, &target, width, height, lambda).expect("loss");
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        let scale = grad.iter().flatten().fold(0.0f64, |a, g| a.max(g.abs()));
        for p in 0..rendered.len() {
            for c in 0..3 {
                // The L1 kink: a central difference across x = y is meaningless.
                if (rendered[p][c] - target[p][c]).abs() < 10.0 * h {
                    continue;
                }
                let mut plus = rendered.clone();
                plus[p][c] += h;
                let mut minus = rendered.clone();
                minus[p][c] -= h;
                let (lp, _) = photometric_loss(&plus, &target, width, height, lambda).unwrap();
                let (lm, _) = photometric_loss(&minus, &target, width, height, lambda).unwrap();
                let numeric = (lp - lm) / (2.0 * h);
                worst = worst.max((numeric - grad[p][c]).abs());
            }
        }
        assert!(
            worst < 1e-7 * scale,
            "λ {lambda}: worst |fd − analytic| {worst:e}, gradient scale {scale:e}"
        );
    }
}

/// Per-pixel sum of the zero-padded window over the image: Σ_{taps inside} w(dx)·w(dy).
fn window_mass(i: usize, j: usize, width: usize, height: usize) -> f64 {
    let w = gaussian_window(1.5);
    let along = |at: usize, len: usize| -> f64 {
        (0..11)
            .filter(|&k| {
                let pos = at as isize + k as isize - 5;
                pos >= 0 && pos < len as isize
            })
            .map(|k| w[k])
            .sum()
    };
    along(i, width) * along(j, height)
}

#[test]
fn ssim_of_constant_images_has_a_closed_form() {
    // x ≡ a, y ≡ b: with window mass W (1 inside, less at the zero-padded border)
    // μx = aW, σx² = a²W(1−W), σxy = abW(1−W), so
    // ssim = (2abW² + C1)(2abW(1−W) + C2) / (((a²+b²)W² + C1)((a²+b²)W(1−W) + C2)).
    let (c1, c2) = (1e-4, 9e-4);
    for (width, height) in [(21, 17), (1, 1), (5, 3)] {
        let (a, b) = (0.7, 0.4);
        let rendered = vec![[a, a, a]; width * height];
        let target = vec![[b, b, b]; width * height];
        let map = ssim_map(&rendered, &target, width, height).expect("ssim map");
        for j in 0..height {
            for i in 0..width {
                let w = window_mass(i, j, width, height);
                let expected = (2.0 * a * b * w * w + c1) * (2.0 * a * b * w * (1.0 - w) + c2)
                    / (((a * a + b * b) * w * w + c1) * ((a * a + b * b) * w * (1.0 - w) + c2));
                let got = map[j * width + i][0];
                assert!(
                    (got - expected).abs() < 1e-12,
                    "{width}×{height} pixel ({i}, {j}): {got} vs {expected}"
                );
            }
        }
    }
    // Far from the border the window is whole: the luminance term alone.
    let big = ssim_map(&vec![[0.7; 3]; 21 * 17], &vec![[0.4; 3]; 21 * 17], 21, 17).unwrap();
    let interior = (2.0 * 0.7 * 0.4 + c1) / (0.7f64 * 0.7 + 0.4 * 0.4 + c1);
    assert!((big[8 * 21 + 10][1] - interior).abs() < 1e-12);
}

#[test]
fn identical_images_have_ssim_one_zero_loss_and_infinite_psnr() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let image = random_image(19 * 7, &mut rng);
    assert!((ssim(&image, &image, 19, 7).unwrap() - 1.0).abs() < 1e-14);
    let (loss, grad) = photometric_loss(&image, &image, 19, 7, 0.2).unwrap();
    assert!(loss.abs() < 1e-14);
    // SSIM is at its maximum and L1's subgradient is 0: the gradient vanishes.
    assert!(grad.iter().flatten().all(|g| g.abs() < 1e-14));
    assert_eq!(psnr(&image, &image, 19, 7).unwrap(), f64::INFINITY);
}

#[test]
fn psnr_and_l1_of_a_uniform_offset() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let target: Vec<[f64; 3]> = (0..30)
        .map(|_| {
            [
                rng.gen_range(0.0..0.9),
                rng.gen_range(0.0..0.9),
                rng.gen_range(0.0..0.9),
            ]
        })
        .collect();
    let rendered: Vec<[f64; 3]> = target.iter().map(|px| px.map(|v| v + 0.1)).collect();
    // MSE 0.01 → 20 dB.
    assert!((psnr(&rendered, &target, 6, 5).unwrap() - 20.0).abs() < 1e-9);
    // λ = 0: the loss is the L1 mean, 0.1, and every gradient is 1/(3·30).
    let (loss, grad) =
        photometric_loss_with_options(&rendered, &target, 6, 5, &LossOptions::with_lambda(0.0))
            .unwrap();
    assert!((loss - 0.1).abs() < 1e-12);
    assert!(grad
        .iter()
        .flatten()
        .all(|&g| (g - 1.0 / 90.0).abs() < 1e-15));
}

fn to_rgba(image: &[[f64; 3]], rng: &mut ChaCha8Rng) -> Vec<[f32; 4]> {
    // Alpha is random: the loss must ignore it.
    image
        .iter()
        .map(|px| [px[0] as f32, px[1] as f32, px[2] as f32, rng.gen()])
        .collect()
}

fn to_rgb(image: &[[f32; 4]]) -> Vec<[f64; 3]> {
    image
        .iter()
        .map(|px| [f64::from(px[0]), f64::from(px[1]), f64::from(px[2])])
        .collect()
}

/// `(relative loss error, ‖Δgrad‖/‖grad‖, max |Δgrad| / max |grad|)` of GPU vs reference.
fn compare(
    ctx: &GpuContext,
    rendered: &[[f32; 4]],
    target: &[[f32; 4]],
    width: usize,
    height: usize,
    lambda: f64,
) -> (f64, f64, f64) {
    let options = LossOptions::with_lambda(lambda);
    let (gpu_loss, gpu_grad) =
        photometric_loss_on_gpu(ctx, rendered, target, width as u32, height as u32, &options)
            .expect("gpu loss");
    // The reference sees exactly the f32 inputs the GPU saw.
    let (cpu_loss, cpu_grad) =
        photometric_loss_with_options(&to_rgb(rendered), &to_rgb(target), width, height, &options)
            .expect("cpu loss");
    assert_eq!(gpu_grad.len(), width * height);
    assert!(gpu_grad.iter().all(|g| g[3] == 0.0), "alpha gradient is 0");
    let mut diff2 = 0.0;
    let mut norm2 = 0.0;
    let mut max_diff: f64 = 0.0;
    let mut max_grad: f64 = 0.0;
    for (g, c) in gpu_grad.iter().zip(&cpu_grad) {
        for k in 0..3 {
            let d = f64::from(g[k]) - c[k];
            diff2 += d * d;
            norm2 += c[k] * c[k];
            max_diff = max_diff.max(d.abs());
            max_grad = max_grad.max(c[k].abs());
        }
    }
    (
        (f64::from(gpu_loss) - cpu_loss).abs() / cpu_loss.abs(),
        (diff2 / norm2).sqrt(),
        max_diff / max_grad,
    )
}

#[test]
fn gpu_loss_and_gradient_match_the_reference() {
    let ctx = context();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for (width, height) in [(37, 29), (64, 48), (1, 1), (5, 3), (200, 3), (3, 130)] {
        let target_rgb = random_image(width * height, &mut rng);
        // Two regimes: unrelated random images (SSIM ≈ 0) and a noisy copy (SSIM near 1).
        let related = noisy_copy(&target_rgb, 0.05, &mut rng);
        let unrelated = random_image(width * height, &mut rng);
        let target = to_rgba(&target_rgb, &mut rng);
        for (name, rendered_rgb) in [("unrelated", &unrelated), ("noisy copy", &related)] {
            let rendered = to_rgba(rendered_rgb, &mut rng);
            for lambda in [0.2, 1.0] {
                let (loss_err, grad_err, max_err) =
                    compare(&ctx, &rendered, &target, width, height, lambda);
                println!(
                    "{width}×{height} {name} λ {lambda}: loss rel {loss_err:.2e}, grad rel \
                     (norm) {grad_err:.2e}, max {max_err:.2e}"
                );
                assert!(
                    loss_err < 1e-5,
                    "{width}×{height} {name} λ {lambda}: loss {loss_err:e}"
                );
                assert!(
                    grad_err < 1e-4,
                    "{width}×{height} {name} λ {lambda}: grad {grad_err:e}"
                );
                assert!(
                    max_err < 1e-4,
                    "{width}×{height} {name} λ {lambda}: max {max_err:e}"
                );
            }
        }
    }
}

/// A training step skips the value: same gradient, no reduction, and the value buffer keeps
/// what the last reduction wrote. Several encodes share one submission.
#[test]
fn value_is_optional_and_encodes_share_a_submission() {
    let ctx = context();
    let (width, height) = (40u32, 23u32);
    let pixels = (width * height) as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let target = to_rgba(&random_image(pixels, &mut rng), &mut rng);
    let first = to_rgba(&random_image(pixels, &mut rng), &mut rng);
    let second = to_rgba(&random_image(pixels, &mut rng), &mut rng);
    let loss = PhotometricLoss::new(&ctx, width, height).expect("pipelines");
    let buf =
        |data: &[[f32; 4]]| ctx.storage_buffer_from_slice("img", data, wgpu::BufferUsages::empty());
    let (target_buf, first_buf, second_buf) = (buf(&target), buf(&first), buf(&second));
    let grad_first =
        ctx.storage_buffer_zeroed("g1", pixels as u64 * 16, wgpu::BufferUsages::empty());
    let grad_second =
        ctx.storage_buffer_zeroed("g2", pixels as u64 * 16, wgpu::BufferUsages::empty());
    let mut encoder = ctx.encoder("two losses");
    loss.encode(&mut encoder, &first_buf, &target_buf, &grad_first, true)
        .expect("encode first");
    loss.encode(&mut encoder, &second_buf, &target_buf, &grad_second, false)
        .expect("encode second");
    let before = ctx.syncs();
    let reads = ctx
        .submit_and_read::<f32>(
            encoder,
            &[
                (loss.value_buffer(), 1),
                (&grad_first, 4 * pixels as u64),
                (&grad_second, 4 * pixels as u64),
            ],
        )
        .expect("readback");
    assert_eq!(ctx.syncs(), before + 1);
    let options = LossOptions::default();
    let (w, h) = (width as usize, height as usize);
    let (cpu_first, grad_cpu_first) =
        photometric_loss_with_options(&to_rgb(&first), &to_rgb(&target), w, h, &options).unwrap();
    let (_, grad_cpu_second) =
        photometric_loss_with_options(&to_rgb(&second), &to_rgb(&target), w, h, &options).unwrap();
    // The value is the first pair's: the second encode did not reduce.
    assert!((f64::from(reads[0][0]) - cpu_first).abs() < 1e-5 * cpu_first);
    for (gpu, cpu) in [(&reads[1], &grad_cpu_first), (&reads[2], &grad_cpu_second)] {
        let scale = cpu.iter().flatten().fold(0.0f64, |a, g| a.max(g.abs()));
        for (p, px) in cpu.iter().enumerate() {
            for c in 0..3 {
                let d = (f64::from(gpu[4 * p + c]) - px[c]).abs();
                assert!(d < 1e-4 * scale, "pixel {p} channel {c}: {d:e}");
            }
        }
    }
}

/// The loss of a fixed pair is bit-identical from run to run (tree reduction, no atomics), and
/// equals the f64 mean of the per-pixel contributions it reduced. 700×400 pixels: three
/// reduction levels (280,000 → 547 → 2 → 1).
#[test]
fn gpu_value_is_deterministic_and_reduces_exactly() {
    let ctx = context();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (width, height) = (700u32, 400u32);
    let pixels = (width * height) as usize;
    let target = to_rgba(&random_image(pixels, &mut rng), &mut rng);
    let rendered = to_rgba(&random_image(pixels, &mut rng), &mut rng);
    let loss = PhotometricLoss::new(&ctx, width, height).expect("pipelines");
    let usage = wgpu::BufferUsages::empty();
    let rendered_buf = ctx.storage_buffer_from_slice("rendered", &rendered, usage);
    let target_buf = ctx.storage_buffer_from_slice("target", &target, usage);
    let grad = ctx.storage_buffer_zeroed("grad", pixels as u64 * 16, usage);
    let run = || {
        let mut encoder = ctx.encoder("loss");
        loss.encode(&mut encoder, &rendered_buf, &target_buf, &grad, true)
            .expect("encode");
        let reads = ctx
            .submit_and_read::<f32>(
                encoder,
                &[
                    (loss.value_buffer(), 1),
                    (loss.per_pixel_buffer(), pixels as u64),
                ],
            )
            .expect("readback");
        (reads[0][0], reads[1].clone())
    };
    let (a, per_pixel) = run();
    let (b, _) = run();
    assert_eq!(a.to_bits(), b.to_bits());
    let mean = per_pixel.iter().map(|&v| f64::from(v)).sum::<f64>() / (3 * pixels) as f64;
    assert!(
        (f64::from(a) - mean).abs() < 1e-6 * mean,
        "reduced {a} vs f64 mean {mean}"
    );
}

#[test]
fn bad_buffers_and_sizes_are_errors() {
    let ctx = context();
    let loss = PhotometricLoss::new(&ctx, 8, 8).expect("pipelines");
    let small = ctx.storage_buffer_zeroed("small", 16 * 63, wgpu::BufferUsages::empty());
    let right = ctx.storage_buffer_zeroed("right", 16 * 64, wgpu::BufferUsages::empty());
    let mut encoder = ctx.encoder("bad");
    assert!(matches!(
        loss.encode(&mut encoder, &small, &right, &right, true),
        Err(TrainError::BufferTooSmall {
            which: "rendered",
            ..
        })
    ));
    let other = ctx.storage_buffer_zeroed("other", 16 * 64, wgpu::BufferUsages::empty());
    assert!(matches!(
        loss.encode(&mut encoder, &right, &other, &right, false),
        Err(TrainError::AliasedBuffers {
            written: "gradient",
            read: "rendered"
        })
    ));
    // One pixel more than the storage binding limit allows: refused before any allocation.
    let limit = ctx.limits().max_storage_buffer_binding_size;
    let side = ((limit / 16) as f64).sqrt() as u32 + 1;
    assert!(matches!(
        PhotometricLoss::new(&ctx, side, side),
        Err(TrainError::TooLarge { .. })
    ));
    assert!(matches!(
        PhotometricLoss::new(&ctx, 0, 5),
        Err(TrainError::EmptyImage { .. })
    ));
    assert!(matches!(
        photometric_loss_on_gpu(
            &ctx,
            &[[0.0; 4]; 3],
            &[[0.0; 4]; 4],
            2,
            2,
            &LossOptions::default()
        ),
        Err(TrainError::ImageSize {
            which: "rendered",
            ..
        })
    ));
}
