//! Timings of the training kernels: the photometric loss (gradient only, and with the value
//! reduced and read back) at image sizes of the MipNeRF360 / 4 kind, and one Adam step over
//! parameter vectors of realistic length. Data resident on the GPU; each sample is encode +
//! submit + wait.
//!
//! `cargo test --bench train_kernels -- [WIDTHxHEIGHT...]` (the dev profile; dependencies are
//! optimized there anyway).

use std::time::{Duration, Instant};

use glomesh::gpu::GpuContext;
use glomesh::train::{AdamGpu, AdamState, AdamStep, PhotometricLoss};

const REPEATS: usize = 7;

fn median(mut samples: Vec<Duration>) -> Duration {
    samples.sort();
    samples[samples.len() / 2]
}

fn time(mut run: impl FnMut()) -> Duration {
    run(); // warm-up: pipeline caches, first-touch allocation
    median(
        (0..REPEATS)
            .map(|_| {
                let start = Instant::now();
                run();
                start.elapsed()
            })
            .collect(),
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let mut sizes: Vec<(u32, u32)> = std::env::args()
        .skip(1)
        .filter_map(|a| {
            let (w, h) = a.split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        })
        .collect();
    if sizes.is_empty() {
        sizes = vec![(640, 480), (1245, 825)];
    }
    let ctx = GpuContext::new()?;
    println!(
        "adapter: {} ({})",
        ctx.adapter_info().name,
        ctx.adapter_info().backend
    );
    for &(width, height) in &sizes {
        let pixels = (width * height) as usize;
        let mut state = 7u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1 << 24) as f32
        };
        let image: Vec<[f32; 4]> = (0..pixels).map(|_| [next(), next(), next(), 1.0]).collect();
        let target: Vec<[f32; 4]> = (0..pixels).map(|_| [next(), next(), next(), 1.0]).collect();
        let loss = PhotometricLoss::new(&ctx, width, height)?;
        let usage = wgpu::BufferUsages::empty();
        let rendered = ctx.storage_buffer_from_slice("rendered", &image, usage);
        let target = ctx.storage_buffer_from_slice("target", &target, usage);
        let grad = ctx.storage_buffer_zeroed("grad", pixels as u64 * 16, usage);
        let gradient_only = time(|| {
            let mut encoder = ctx.encoder("bench loss");
            loss.encode(&mut encoder, &rendered, &target, &grad, false)
                .expect("encode");
            ctx.submit_and_wait(encoder).expect("submit");
        });
        let with_value = time(|| {
            let mut encoder = ctx.encoder("bench loss");
            loss.encode(&mut encoder, &rendered, &target, &grad, true)
                .expect("encode");
            ctx.submit_and_wait(encoder).expect("submit");
            std::hint::black_box(loss.read_value(&ctx).expect("read"));
        });
        println!(
            "loss {width}×{height}: gradient {gradient_only:>9.2?}, gradient + value read \
             {with_value:>9.2?}"
        );
    }

    let adam = AdamGpu::new(&ctx)?;
    for len in [1u32 << 20, 59 << 17] {
        let values = vec![0.5f32; len as usize];
        let usage = wgpu::BufferUsages::empty();
        let params = ctx.storage_buffer_from_slice("params", &values, usage);
        let grads = ctx.storage_buffer_from_slice("grads", &values, usage);
        let state = AdamState::new(&ctx, len);
        let mut step = 0;
        let elapsed = time(|| {
            step += 1;
            let mut encoder = ctx.encoder("bench adam");
            adam.encode_step(
                &ctx,
                &mut encoder,
                &params,
                &grads,
                &state,
                AdamStep { step, lr: 1e-3 },
            )
            .expect("encode");
            ctx.submit_and_wait(encoder).expect("submit");
        });
        println!("adam step over {len} f32: {elapsed:>9.2?}");
    }
    Ok(())
}
