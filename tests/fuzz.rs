//! Fuzzing on the stable toolchain: one target per parser (database, binary and text models,
//! splat PLY, OBJ/PLY/OFF/glb meshes, checkpoints, images). Each target mutates seeds made from
//! fixtures (bit flips, interesting integers, truncation, splices, random bytes) with a seeded
//! generator and calls the library parser in-process. A panic (caught) or an allocation beyond
//! the cap fails the target and saves the input under `CARGO_TARGET_TMPDIR/fuzz-crashes/`.
//!
//! `fuzz_smoke` (in CI) runs a few hundred inputs per target. The ignored `fuzz_<target>` tests
//! run for `GLOMESH_FUZZ_SECS` seconds (default 60) each, e.g.
//! `GLOMESH_FUZZ_SECS=600 cargo test --release --test fuzz -- --ignored --test-threads 2`.
//! `GLOMESH_FUZZ_SEED` changes the generator's seed (default 1).

#[path = "fuzz/alloc.rs"]
mod alloc;
#[path = "fuzz/mutate.rs"]
mod mutate;
#[path = "fuzz/targets.rs"]
mod targets;

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static ALLOC: alloc::CountingAlloc = alloc::CountingAlloc;

/// Parses one input; errors are fine, panics and unbounded allocations are not.
pub type Parse = Box<dyn Fn(&[u8])>;

/// A parser under test: its seeds and the call that parses one input.
pub struct Target {
    pub name: &'static str,
    pub seeds: Vec<Vec<u8>>,
    pub parse: Parse,
}

/// Peak live bytes one input may allocate: generous for the seeds (a few MB decoded), far
/// below what a header count that sized a buffer would ask for.
fn allocation_cap(input_len: usize) -> usize {
    (256 << 20) + 64 * input_len
}

struct Outcome {
    inputs: u64,
    failures: Vec<String>,
}

fn seed() -> u64 {
    std::env::var("GLOMESH_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

fn save(target: &str, k: u64, input: &[u8]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-crashes");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{target}-{}-{k}.bin", seed()));
    std::fs::write(&path, input).unwrap();
    path
}

/// Runs `target` on `iterations` inputs or for `budget`, whichever ends first.
fn fuzz(target: &Target, iterations: u64, budget: Duration) -> Outcome {
    let start = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(seed() ^ fnv(target.name));
    let mut failures = Vec::new();
    let mut k = 0;
    // The seeds themselves first: they must parse without a panic too.
    while k < iterations && start.elapsed() < budget && failures.len() < 5 {
        let input = match target.seeds.get(k as usize) {
            Some(s) => s.clone(),
            None => mutate::mutate(&mut rng, &target.seeds),
        };
        alloc::reset_peak();
        alloc::set_context(target.name, k);
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| (target.parse)(&input)));
        let peak = alloc::peak();
        if result.is_err() {
            let path = save(target.name, k, &input);
            failures.push(format!(
                "{}: input {k} panicked (saved {})",
                target.name,
                path.display()
            ));
        } else if peak > allocation_cap(input.len()) {
            let path = save(target.name, k, &input);
            failures.push(format!(
                "{}: input {k} ({} bytes) allocated {peak} bytes at peak (saved {})",
                target.name,
                input.len(),
                path.display()
            ));
        }
        k += 1;
    }
    Outcome {
        inputs: k,
        failures,
    }
}

fn fnv(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}

fn run(names: &[&str], iterations: u64, budget: Duration) {
    let mut failures = Vec::new();
    for target in targets::all() {
        if !names.is_empty() && !names.contains(&target.name) {
            continue;
        }
        let start = Instant::now();
        let outcome = fuzz(&target, iterations, budget);
        println!(
            "fuzz {:<10} {:>8} inputs in {:>7.1} s, {} failures",
            target.name,
            outcome.inputs,
            start.elapsed().as_secs_f64(),
            outcome.failures.len()
        );
        failures.extend(outcome.failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// CI: a few hundred inputs per target.
#[test]
fn fuzz_smoke() {
    run(&[], 300, Duration::from_secs(3));
}

fn long(name: &str) {
    let secs = std::env::var("GLOMESH_FUZZ_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    run(&[name], u64::MAX, Duration::from_secs(secs));
}

macro_rules! long_targets {
    ($($test:ident => $name:literal),* $(,)?) => {
        $(
            #[test]
            #[ignore = "long fuzz run: GLOMESH_FUZZ_SECS seconds"]
            fn $test() {
                long($name);
            }
        )*
    };
}

long_targets! {
    fuzz_database => "database",
    fuzz_model_bin => "model-bin",
    fuzz_model_txt => "model-txt",
    fuzz_splat_ply => "splat-ply",
    fuzz_mesh_obj => "mesh-obj",
    fuzz_mesh_ply => "mesh-ply",
    fuzz_mesh_off => "mesh-off",
    fuzz_mesh_glb => "mesh-glb",
    fuzz_checkpoint => "checkpoint",
    fuzz_image => "image",
}
