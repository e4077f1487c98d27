//! Prefix-sum timings: GPU scan (encode + submit + wait, data resident on the GPU) for both
//! variants vs a plain CPU loop, at 1 M and 16 M elements.
//!
//! Run without building release (the bench profile would rebuild every dependency optimized):
//! `cargo test --bench prefix_sum -- [sizes...]`; dependencies are opt-level 2 in dev anyway.

use std::time::{Duration, Instant};

use glomesh::gpu::prefix_sum::scan_exclusive_cpu;
use glomesh::gpu::{GpuContext, PrefixSum, ScanVariant};

const REPEATS: usize = 5;

fn median(mut samples: Vec<Duration>) -> Duration {
    samples.sort();
    samples[samples.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    let sizes: Vec<u32> = {
        let args: Vec<u32> = std::env::args()
            .skip(1)
            .filter_map(|a| a.parse().ok())
            .collect();
        if args.is_empty() {
            vec![1 << 20, 1 << 24]
        } else {
            args
        }
    };
    let ctx = GpuContext::new()?;
    println!(
        "adapter: {} ({})",
        ctx.adapter_info().name,
        ctx.adapter_info().backend
    );
    let mut variants = vec![ScanVariant::Portable];
    if ctx.features().subgroups {
        variants.push(ScanVariant::Subgroup);
    }
    for &len in &sizes {
        // Realistic tile-count-like values, seeded and cheap: a small LCG.
        let mut state = 12345u32;
        let values: Vec<u32> = (0..len)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                state >> 26
            })
            .collect();
        let cpu_times: Vec<Duration> = (0..REPEATS)
            .map(|_| {
                let start = Instant::now();
                std::hint::black_box(scan_exclusive_cpu(std::hint::black_box(&values)));
                start.elapsed()
            })
            .collect();
        // The same loop writing into an existing buffer: no allocation or first-touch page faults.
        let mut scanned = vec![0u32; values.len()];
        let cpu_in_place: Vec<Duration> = (0..REPEATS)
            .map(|_| {
                let start = Instant::now();
                let mut run = 0u32;
                for (out, &value) in scanned.iter_mut().zip(std::hint::black_box(&values)) {
                    *out = run;
                    run = run.wrapping_add(value);
                }
                std::hint::black_box((&scanned, run));
                start.elapsed()
            })
            .collect();
        println!(
            "len {len:>9}: CPU loop {:>9.2?} (new Vec), {:>9.2?} (existing buffer)",
            median(cpu_times),
            median(cpu_in_place)
        );
        let (expected, expected_total) = scan_exclusive_cpu(&values);

        let input = ctx.storage_buffer_from_slice("input", &values, wgpu::BufferUsages::empty());
        let output =
            ctx.storage_buffer_zeroed("output", u64::from(len) * 4, wgpu::BufferUsages::empty());
        for &variant in &variants {
            let scan = PrefixSum::with_variant(&ctx, variant)?;
            let scratch = scan.scratch(&ctx, len);
            let mut times = Vec::new();
            // One warm-up run (driver-side shader compilation), then timed runs.
            for _ in 0..=REPEATS {
                let start = Instant::now();
                let mut encoder = ctx.encoder("bench");
                scan.scan_exclusive(&ctx, &mut encoder, &input, &output, len, &scratch)?;
                let syncs = ctx.syncs();
                ctx.submit_and_wait(encoder)?;
                assert_eq!(ctx.syncs() - syncs, 1);
                times.push(start.elapsed());
            }
            times.remove(0);
            let syncs = ctx.syncs();
            let start = Instant::now();
            let (got, total) = scan.scan_exclusive_vec(&ctx, &values)?;
            let with_transfer = start.elapsed();
            let vec_syncs = ctx.syncs() - syncs;
            let ok = got == expected && total == expected_total;
            println!(
                "len {len:>9}: GPU {variant:?} scan {:>9.2?} (resident, 1 sync); \
                 scan_exclusive_vec incl. upload+readback {with_transfer:>9.2?} ({vec_syncs} sync); \
                 matches CPU: {ok}",
                median(times)
            );
        }
    }
    Ok(())
}
