//! GPU exclusive scan against the CPU scan, both variants, on lavapipe-sized inputs.

use glomesh::gpu::prefix_sum::scan_exclusive_cpu;
use glomesh::gpu::{GpuContext, GpuOptions, PrefixSum, PrefixSumError, ScanVariant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// Around the 2048-element block and 128-thread boundaries, and two levels at 1_000_003; three
// levels (more than 2048² elements) are covered by `sixteen_million_scan_matches_cpu`.
const SIZES: [usize; 11] = [
    0, 1, 255, 256, 257, 2047, 2048, 2049, 4097, 1_000_003, 4_194_305,
];

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    GpuContext::with_options(&GpuOptions::default()).expect("an adapter (lavapipe)")
}

/// Small values (realistic counts) mixed with values near u32::MAX so that sums wrap.
fn random_input(len: usize, seed: u64) -> Vec<u32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..len)
        .map(|_| {
            if rng.gen_bool(0.02) {
                u32::MAX - rng.gen_range(0..16)
            } else {
                rng.gen_range(0..64)
            }
        })
        .collect()
}

fn check_variant(ctx: &GpuContext, variant: ScanVariant) {
    let scan = PrefixSum::with_variant(ctx, variant).expect("pipelines");
    for (index, &len) in SIZES.iter().enumerate() {
        let input = random_input(len, 17 + index as u64);
        let syncs_before = ctx.syncs();
        let (gpu, gpu_total) = scan.scan_exclusive_vec(ctx, &input).expect("scan");
        assert_eq!(
            ctx.syncs() - syncs_before,
            1,
            "one sync per scan_exclusive_vec"
        );
        let (cpu, cpu_total) = scan_exclusive_cpu(&input);
        assert_eq!(gpu.len(), len);
        if let Some(first_bad) = (0..len).find(|&i| gpu[i] != cpu[i]) {
            panic!(
                "{variant:?} len {len}: first mismatch at {first_bad}: gpu {} cpu {}",
                gpu[first_bad], cpu[first_bad]
            );
        }
        assert_eq!(gpu_total, cpu_total, "{variant:?} total, len {len}");
    }
}

#[test]
fn portable_scan_matches_cpu() {
    let ctx = context();
    check_variant(&ctx, ScanVariant::Portable);
}

#[test]
fn subgroup_scan_matches_cpu_or_is_refused() {
    let ctx = context();
    if ctx.features().subgroups {
        check_variant(&ctx, ScanVariant::Subgroup);
    } else {
        let refused = PrefixSum::with_variant(&ctx, ScanVariant::Subgroup);
        assert!(matches!(
            refused,
            Err(PrefixSumError::SubgroupsUnavailable { .. })
        ));
    }
}

/// The renderer's largest expected size (tile-intersection counts), once, on the best variant.
#[test]
fn sixteen_million_scan_matches_cpu() {
    let ctx = context();
    let scan = PrefixSum::new(&ctx).expect("pipelines");
    let input = random_input((1 << 24) + 3, 5);
    let (gpu, total) = scan.scan_exclusive_vec(&ctx, &input).expect("scan");
    let (cpu, cpu_total) = scan_exclusive_cpu(&input);
    assert!(gpu == cpu, "{:?} scan differs from CPU", scan.variant());
    assert_eq!(total, cpu_total);
}

#[test]
fn sums_wrap_modulo_2_pow_32() {
    let ctx = context();
    let scan = PrefixSum::new(&ctx).expect("pipelines");
    let (out, total) = scan
        .scan_exclusive_vec(&ctx, &[u32::MAX, u32::MAX, 5, 1])
        .expect("scan");
    assert_eq!(out, vec![0, u32::MAX, u32::MAX - 1, 3]);
    assert_eq!(total, 4);
}

/// Several scans of different lengths, one in place, encoded in one encoder: one sync total.
#[test]
fn encoded_scans_share_one_submission() {
    let ctx = context();
    let scan = PrefixSum::new(&ctx).expect("pipelines");
    let a = random_input(3000, 1);
    let b = random_input(70_000, 2);
    let buf_a = ctx.storage_buffer_from_slice("a", &a, wgpu::BufferUsages::empty());
    let out_a = ctx.storage_buffer_zeroed("out a", 3000 * 4, wgpu::BufferUsages::empty());
    let buf_b = ctx.storage_buffer_from_slice("b", &b, wgpu::BufferUsages::empty());
    let scratch_a = scan.scratch(&ctx, 3000);
    let scratch_b = scan.scratch(&ctx, 100_000);
    let mut encoder = ctx.encoder("two scans");
    scan.scan_exclusive(&ctx, &mut encoder, &buf_a, &out_a, 3000, &scratch_a)
        .expect("encode a");
    scan.scan_exclusive(&ctx, &mut encoder, &buf_b, &buf_b, 70_000, &scratch_b)
        .expect("encode b in place");
    let before = ctx.syncs();
    let reads = ctx
        .submit_and_read::<u32>(
            encoder,
            &[
                (&out_a, 3000),
                (scratch_a.total(), 1),
                (&buf_b, 70_000),
                (scratch_b.total(), 1),
            ],
        )
        .expect("readback");
    assert_eq!(ctx.syncs(), before + 1);
    let (cpu_a, total_a) = scan_exclusive_cpu(&a);
    let (cpu_b, total_b) = scan_exclusive_cpu(&b);
    assert_eq!(reads[0], cpu_a);
    assert_eq!(reads[1], vec![total_a]);
    assert_eq!(reads[2], cpu_b);
    assert_eq!(reads[3], vec![total_b]);
}

#[test]
fn bad_arguments_are_errors() {
    let ctx = context();
    let scan = PrefixSum::new(&ctx).expect("pipelines");
    let small = ctx.storage_buffer_zeroed("small", 400, wgpu::BufferUsages::empty());
    let big = ctx.storage_buffer_zeroed("big", 4000, wgpu::BufferUsages::empty());
    let scratch = scan.scratch(&ctx, 1000);
    let mut encoder = ctx.encoder("bad");
    let too_small = scan.scan_exclusive(&ctx, &mut encoder, &big, &small, 1000, &scratch);
    assert!(matches!(
        too_small,
        Err(PrefixSumError::BufferTooSmall {
            which: "output",
            ..
        })
    ));
    let over_capacity = scan.scan_exclusive(&ctx, &mut encoder, &big, &big, 1001, &scratch);
    assert!(matches!(
        over_capacity,
        Err(PrefixSumError::ScratchTooSmall { .. })
    ));
    let uniform = ctx.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("uniform"),
        size: 4000,
        usage: wgpu::BufferUsages::UNIFORM,
        mapped_at_creation: false,
    });
    let not_storage = scan.scan_exclusive(&ctx, &mut encoder, &uniform, &big, 10, &scratch);
    assert!(matches!(
        not_storage,
        Err(PrefixSumError::NotStorage { which: "input" })
    ));
}
