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
    /// Quality report of a triangle mesh (OBJ, PLY, OFF, glTF): S3, degenerate faces by class,
    /// gradation, topology; optionally cross-checked face by face against CGAL.
    Quality {
        /// The mesh file.
        mesh: PathBuf,
        /// Cross-check every face's collinear/needle/cap flags with CGAL's PMP predicates.
        #[arg(long)]
        cgal: bool,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also write a self-contained HTML page (rendering, charts, table).
        #[arg(long, value_name = "OUT.html")]
        html: Option<PathBuf>,
        /// A tet mesh in `.tet` text ("v x y z" / "t a b c d", 0-based): tet mean ratio stats.
        #[arg(long, value_name = "FILE")]
        tets: Option<PathBuf>,
        /// Needle threshold: longest/shortest edge >= this.
        #[arg(long, value_name = "R", default_value_t = 10.0)]
        needle_ratio: f64,
        /// Cap threshold: largest angle >= this, degrees in [90, 180].
        #[arg(long, value_name = "DEG", default_value_t = 160.0)]
        cap_angle: f64,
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
        Command::Quality {
            mesh,
            cgal,
            json,
            html,
            tets,
            needle_ratio,
            cap_angle,
        } => {
            use glomesh::mesh::{quality_cgal, report, report_html, tet_file};
            let options = glomesh::mesh::QualityOptions {
                needle_ratio,
                cap_angle_deg: cap_angle,
                ..Default::default()
            };
            report::check_options(&options)?;
            let tri = glomesh::mesh::read_mesh(&mesh)?;
            let mut doc =
                report::QualityDocument::new(&mesh, glomesh::mesh::quality_report(&tri, &options));
            if cgal {
                doc.cgal = Some(quality_cgal::cgal_cross_check(
                    &tri,
                    &options,
                    &Default::default(),
                )?);
            }
            if let Some(path) = &tets {
                let t = tet_file::read_tet_file(path)?;
                doc.tets = Some(report::TetFileQuality::new(path, &t, options.s3_bins));
            }
            if let Some(out) = &html {
                report_html::write_quality_html(out, &doc, &tri, &options)?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&doc)?);
            } else {
                print!("{}", doc.to_text());
                if let Some(out) = &html {
                    println!("html  {}", out.display());
                }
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
