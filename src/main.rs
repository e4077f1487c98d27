//! The glomesh command line: parse, call the library, print.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "glomesh",
    version,
    about = "Photos to lean, clean, measured meshes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarize a COLMAP database (file) or sparse model (directory, bin or txt).
    ColmapInfo {
        /// `database.db` or a sparse model directory such as `sparse/0`.
        path: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also check that every image exists in this directory with its camera's size.
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
    },
    /// Show the GPU adapter wgpu picks (override with GLOMESH_ADAPTER / WGPU_BACKEND), its
    /// features and limits.
    GpuInfo {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::ColmapInfo { path, json, images } => {
            let summary = glomesh::io::summary::summarize(&path, images.as_deref())?;
            if json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                print!("{summary}");
            }
        }
        Command::GpuInfo { json } => {
            let report = glomesh::gpu::GpuContext::new()?.report();
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                let f = &report.features;
                println!(
                    "adapter      {} ({}, {})",
                    report.name, report.backend, report.device_type
                );
                println!("driver       {} {}", report.driver, report.driver_info);
                println!(
                    "features     f32 atomics {}, subgroups {} (size {}..{}), timestamps {}",
                    f.f32_atomics,
                    f.subgroups,
                    f.subgroup_min_size,
                    f.subgroup_max_size,
                    f.timestamps
                );
                println!(
                    "limits       storage binding {} MiB, workgroup memory {} KiB, {} invocations",
                    report.limits.max_storage_buffer_binding_size >> 20,
                    report.limits.max_compute_workgroup_storage_size >> 10,
                    report.limits.max_compute_invocations_per_workgroup
                );
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // wgpu probes every backend; on machines without a GL driver its EGL probe logs an error that
    // means nothing when Vulkan is present. RUST_LOG still overrides.
    env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("warn,wgpu_hal::gles=off"),
    )
    .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the library's errors already read "<file>: <what>"; fold any message
            // from a dependency that spans lines.
            let message = e.to_string();
            let parts: Vec<&str> = message
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("error: {}", parts.join(" "));
            ExitCode::FAILURE
        }
    }
}
