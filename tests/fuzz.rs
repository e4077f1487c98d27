//! Fuzzing on the stable toolchain: one target per parser (database, binary and text models,
//! splat PLY, OBJ/PLY/OFF/glb meshes, checkpoints, images). Each target mutates seeds made from
//! fixtures (bit flips, interesting integers, truncation, splices, random bytes) with a seeded
//! generator and calls the library parser in-process. A panic (caught) or an allocation beyond
//! the cap fails the target and saves the input under `CARGO_TARGET_TMPDIR/fuzz-crashes/`.
//!
//! `fuzz_smoke` (in CI) runs a few hundred inputs per target. The ignored `fuzz_<target>` tests
//! run for `GLOMESH_FUZZ_SECS` seconds (default 60) each, e.g.
//! `GLOMESH_FUZZ_SECS=600 cargo test --release --test fuzz -- --ignored --test-threads 2`.
//! `GLOMESH_FUZZ_SEED` changes the generator's seed (default 1). Each target's line (inputs,
//! seconds, panics, inputs over the allocation cap) goes to stderr past the test harness's
//! capture, so it shows without `--nocapture`, and is appended to
//! `CARGO_TARGET_TMPDIR/fuzz-report.txt` for the README's table.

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
    panics: u64,
    over_cap: u64,
    /// The first few failures, their inputs saved.
    failures: Vec<String>,
}

/// Failing inputs saved per target; the rest are counted.
const SAVED_FAILURES: usize = 5;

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
    let mut out = Outcome {
        inputs: 0,
        panics: 0,
        over_cap: 0,
        failures: Vec::new(),
    };
    let mut k = 0;
    // The seeds themselves first: they must parse without a panic too.
    while k < iterations && start.elapsed() < budget {
        let input = match target.seeds.get(k as usize) {
            Some(s) => s.clone(),
            None => mutate::mutate(&mut rng, &target.seeds),
        };
        alloc::reset_peak();
        alloc::set_context(target.name, k);
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| (target.parse)(&input)));
        let peak = alloc::peak();
        let failure = if result.is_err() {
            out.panics += 1;
            Some("panicked".to_string())
        } else if peak > allocation_cap(input.len()) {
            out.over_cap += 1;
            Some(format!(
                "({} bytes) allocated {peak} bytes at peak",
                input.len()
            ))
        } else {
            None
        };
        if let Some(what) = failure.filter(|_| out.failures.len() < SAVED_FAILURES) {
            let path = save(target.name, k, &input);
            out.failures.push(format!(
                "{}: input {k} {what} (saved {})",
                target.name,
                path.display()
            ));
        }
        k += 1;
    }
    out.inputs = k;
    out
}

fn fnv(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}

/// One line per target, written past libtest's capture (which takes `print!` output only)
/// and appended to the report file.
fn report(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-report.txt");
    if let Ok(mut file) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
    {
        let _ = writeln!(file, "{line}");
    }
}

fn run(names: &[&str], iterations: u64, budget: Duration) {
    let mut failures = Vec::new();
    for target in targets::all() {
        if !names.is_empty() && !names.contains(&target.name) {
            continue;
        }
        let start = Instant::now();
        let outcome = fuzz(&target, iterations, budget);
        report(&format!(
            "fuzz {:<10} {:>9} inputs in {:>7.1} s (seed {}, {} seeds): {} panics, {} over \
             the allocation cap",
            target.name,
            outcome.inputs,
            start.elapsed().as_secs_f64(),
            seed(),
            target.seeds.len(),
            outcome.panics,
            outcome.over_cap
        ));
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
