//! GPU radix sort against the CPU's stable `sort_by_key`, on lavapipe-sized inputs.

use glomesh::gpu::{GpuContext, GpuOptions};
use glomesh::splat::gpu::sort::{bits_for, RadixSort};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn context() -> GpuContext {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // The environment picks the adapter (`WGPU_BACKEND=gl` runs the no-f32-atomics path).
    let options = GpuOptions::from_env().expect("GLOMESH_ADAPTER / WGPU_BACKEND");
    GpuContext::with_options(&options).expect("an adapter (lavapipe)")
}

fn cpu_sort(keys: &[u32], values: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
    let mask = if key_bits >= 32 {
        u32::MAX
    } else {
        (1u32 << key_bits) - 1
    };
    let mut pairs: Vec<(u32, u32)> = keys.iter().copied().zip(values.iter().copied()).collect();
    pairs.sort_by_key(|&(k, _)| k & mask); // stable
    pairs.into_iter().unzip()
}

fn check(sort: &RadixSort, ctx: &GpuContext, keys: &[u32], key_bits: u32, what: &str) {
    // Payload = input position, so any instability shows as a payload mismatch.
    let values: Vec<u32> = (0..keys.len() as u32).collect();
    let syncs = ctx.syncs();
    let (gpu_keys, gpu_values) = sort.sort_vec(ctx, keys, &values, key_bits).expect("sort");
    assert_eq!(ctx.syncs() - syncs, 1, "one sync per sort_vec");
    let (cpu_keys, cpu_values) = cpu_sort(keys, &values, key_bits);
    assert_eq!(gpu_keys.len(), keys.len());
    if let Some(bad) =
        (0..keys.len()).find(|&i| (gpu_keys[i], gpu_values[i]) != (cpu_keys[i], cpu_values[i]))
    {
        panic!(
            "{what}, len {}, bits {key_bits}: first mismatch at {bad}: gpu ({}, {}) cpu ({}, {})",
            keys.len(),
            gpu_keys[bad],
            gpu_values[bad],
            cpu_keys[bad],
            cpu_values[bad]
        );
    }
}

const SIZES: [usize; 8] = [0, 1, 255, 256, 257, 2048, 2049, 100_003];

#[test]
fn full_32_bit_keys_match_stable_cpu_sort() {
    let ctx = context();
    let sort = RadixSort::new(&ctx).expect("pipelines");
    for (s, &len) in SIZES.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + s as u64);
        let keys: Vec<u32> = (0..len).map(|_| rng.gen()).collect();
        check(&sort, &ctx, &keys, 32, "random u32");
    }
}

#[test]
fn many_equal_keys_stay_in_input_order() {
    let ctx = context();
    let sort = RadixSort::new(&ctx).expect("pipelines");
    for (s, &len) in SIZES.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(200 + s as u64);
        // Few distinct values: long runs of equal keys across blocks.
        let keys: Vec<u32> = (0..len)
            .map(|_| rng.gen_range(0..7u32) * 0x0101_0101)
            .collect();
        check(&sort, &ctx, &keys, 32, "seven distinct keys");
        let constant = vec![42u32; len];
        check(&sort, &ctx, &constant, 32, "constant");
        // Positive f32 depths as keys (what the tile pass sorts).
        let depths: Vec<u32> = (0..len)
            .map(|_| rng.gen_range(0.01f32..100.0).to_bits())
            .collect();
        check(&sort, &ctx, &depths, 32, "f32 depth bits");
    }
}

#[test]
fn few_key_bits_sort_tile_ids() {
    let ctx = context();
    let sort = RadixSort::new(&ctx).expect("pipelines");
    for (s, &len) in SIZES.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(300 + s as u64);
        for num_tiles in [1u32, 12, 35, 300] {
            let keys: Vec<u32> = (0..len).map(|_| rng.gen_range(0..num_tiles)).collect();
            check(&sort, &ctx, &keys, bits_for(num_tiles - 1), "tile ids");
        }
    }
    // Bits above key_bits are ignored by the sort (and by the reference).
    let mut rng = ChaCha8Rng::seed_from_u64(400);
    let keys: Vec<u32> = (0..5000).map(|_| rng.gen()).collect();
    check(&sort, &ctx, &keys, 8, "low 8 bits of random keys");
}

#[test]
fn mismatched_lengths_are_an_error() {
    let ctx = context();
    let sort = RadixSort::new(&ctx).expect("pipelines");
    assert!(sort.sort_vec(&ctx, &[1, 2], &[0], 32).is_err());
}
