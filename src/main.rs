//! The glomesh command line: parse, call the library, print.
use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};

mod cli;
mod options;
use cli::{Cli, Command, MapperChoice};
use options::{
    above_zero, at_least_one, check_output, check_triangulate_output, in_range, non_negative,
    positive,
};

fn run(cli: Cli, matches: &clap::ArgMatches) -> anyhow::Result<()> {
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
            in_range(
                "needle-ratio",
                needle_ratio,
                (1.0, f64::MAX),
                "must be a finite ratio >= 1",
            )?;
            in_range(
                "cap-angle",
                cap_angle,
                (90.0, 180.0),
                "must lie in [90, 180] degrees",
            )?;
            if let Some(out) = &html {
                let mut inputs = vec![("mesh", mesh.as_path())];
                inputs.extend(tets.as_deref().map(|t| ("--tets", t)));
                check_output("--html", out, &inputs, &[])?;
            }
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
        Command::EvalMesh {
            mesh,
            gt,
            run,
            images,
            tau,
            samples,
            seed,
            json,
        } => {
            use glomesh::eval::mesh_accuracy as ma;
            let options = ma::MeshAccuracyOptions { samples, tau, seed };
            let report = match &gt {
                Some(gt) => Some(ma::mesh_accuracy_files(&mesh, gt, &options)?),
                None => None,
            };
            let nvs = match (&run, &images) {
                (Some(run), Some(images)) => {
                    let triangles = glomesh::mesh::read_mesh(&mesh)?;
                    Some(glomesh::eval::mesh_nvs::mesh_nvs(&triangles, run, images)?)
                }
                _ => None,
            };
            match (json, &nvs) {
                (true, None) => println!("{}", serde_json::to_string_pretty(&report)?),
                (true, Some(nvs)) => println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({ "accuracy": report, "mesh_nvs": nvs })
                    )?
                ),
                (false, _) => {
                    if let Some(report) = &report {
                        print!("{report}");
                    }
                    if let Some(nvs) = &nvs {
                        println!(
                            "mesh-NVS      {:.2} dB mean PSNR over {} held-out views",
                            nvs.mean_psnr,
                            nvs.views.len()
                        );
                    }
                }
            }
        }
        Command::Sfm {
            database,
            images,
            output,
            text,
            json,
            mapper,
        } => {
            let mut inputs = vec![("--database", database.as_path())];
            inputs.extend(images.as_deref().map(|i| ("--images", i)));
            let written = ["0", "0-txt", "sfm.json"].map(|n| output.join(n));
            check_output("--output", &output, &inputs, &written)?;
            let database = glomesh::io::colmap_db::ColmapDatabase::open(&database)?;
            // Held until OUTPUT is complete: a second run into it is refused.
            let _lock = glomesh::io::lock::OutputLock::acquire(&output)?;
            let mut options = glomesh::sfm::SfmOptions::default();
            match mapper {
                MapperChoice::Auto => {}
                MapperChoice::Global => options.incremental.enabled = false,
                MapperChoice::Incremental => options.incremental.always = true,
            }
            let mut result =
                glomesh::sfm::run_global_sfm(&database, &options, glomesh::sfm::Progress::Stderr)?;
            if let Some(dir) = images {
                glomesh::sfm::output::colour_points(&mut result.model, &dir)?;
            }
            let paths = glomesh::sfm::output::write_sfm_output(&output, &result, text)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&result.stats)?);
            } else {
                for warning in &result.stats.warnings {
                    eprintln!("warning: {warning}");
                }
                print!("{}", result.stats);
                println!("model        {}", paths.model.display());
            }
        }
        Command::Pairs {
            database,
            output,
            k,
            overlap,
        } => {
            use glomesh::features::db_retrieval as dr;
            at_least_one("k", k as u64, "must be at least 1 (0 chooses no pair)")?;
            check_output("--output", &output, &[("--database", &database)], &[])?;
            let database = glomesh::io::colmap_db::ColmapDatabase::open(&database)?;
            let mut names: Vec<String> = database.images()?.into_values().map(|i| i.name).collect();
            names.sort();
            if names.len() < 2 {
                let db = database.path().display();
                anyhow::bail!("{db}: {} image(s); pairs need at least 2", names.len());
            }
            if let Some(name) = names.iter().find(|n| !dr::name_fits_match_list(n)) {
                anyhow::bail!(
                    "{}: image `{}`: COLMAP's match list cannot hold a name with a space or line \
                     break, or one that starts with #",
                    database.path().display(),
                    name.escape_debug()
                );
            }
            let options = glomesh::features::pairs::PairOptions {
                k,
                overlap,
                ..Default::default()
            };
            let pairs = dr::database_pairs(&database, &names, &options)?;
            let mut paired = vec![false; names.len()];
            pairs
                .iter()
                .for_each(|&(i, j)| (paired[i], paired[j]) = (true, true));
            let alone: Vec<&str> = (0..names.len())
                .filter(|&i| !paired[i])
                .map(|i| names[i].as_str())
                .collect();
            if !alone.is_empty() {
                eprintln!(
                    "warning: {} image(s) in no pair (without descriptors?): {}",
                    alone.len(),
                    alone.join(", ")
                );
            }
            if let Some(parent) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", parent.display()))?;
            }
            glomesh::io::write_atomic(&output, dr::match_list(&names, &pairs).as_bytes())
                .map_err(|e| anyhow::anyhow!("{}: {e}", output.display()))?;
            println!(
                "{} pairs of {} images: {}",
                pairs.len(),
                names.len(),
                output.display()
            );
        }
        Command::Triangulate {
            database,
            model,
            output,
            images,
            max_reprojection_error,
            min_triangulation_angle,
            text,
            json,
        } => {
            use glomesh::sfm::triangulate_known as tk;
            above_zero("max-reprojection-error", max_reprojection_error)?;
            non_negative("min-triangulation-angle", Some(min_triangulation_angle))?;
            check_triangulate_output(&output, &model, text)?;
            let mut inputs = vec![("--database", database.as_path())];
            inputs.extend(images.as_deref().map(|i| ("--images", i)));
            let mut text_dir = output.as_os_str().to_owned();
            text_dir.push("-txt");
            check_output(
                "--output",
                &output,
                &inputs,
                &[output.clone(), text_dir.into()],
            )?;
            let database = glomesh::io::colmap_db::ColmapDatabase::open(&database)?;
            let input = glomesh::io::colmap_model::read_model(&model)?;
            let options = tk::TriangulateOptions {
                max_reprojection_error_px: max_reprojection_error,
                min_triangulation_angle_deg: min_triangulation_angle,
                ..Default::default()
            };
            let mut result = tk::triangulate_known_poses(&database, &input, &options)?;
            if let Some(dir) = images {
                glomesh::sfm::output::colour_points(&mut result.model, &dir)?;
            }
            let paths = tk::write_triangulated(&output, &result.model, text)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&result.stats)?);
            } else {
                print!("{}", result.stats);
                println!("model        {}", paths.model.display());
            }
        }
        Command::CompareColmap {
            database,
            images,
            gt,
            colmap_args,
            json,
        } => {
            let options = glomesh::sfm::compare_colmap::CompareOptions {
                mapper_args: colmap_args,
                ..Default::default()
            };
            let comparison = glomesh::sfm::compare_colmap::compare_with_colmap(
                &database,
                &images,
                gt.as_deref(),
                &options,
            )?;
            if json {
                println!("{}", serde_json::to_string_pretty(&comparison)?);
            } else {
                print!("{comparison}");
            }
        }
        Command::Render {
            splats,
            model,
            out,
            depth,
            normals,
            cpu,
            background,
            antialiased,
            near,
        } => {
            use glomesh::splat::render_views::{render_views, CpuReference, RenderViewsOptions};
            // NaN culls nothing and ≤ 0 keeps splats at and behind the camera plane, where the
            // projection divides by zero.
            positive("near", near)?;
            let mut inputs = vec![("--model", model.as_path())];
            inputs.extend(splats.as_deref().map(|p| ("--splats", p)));
            // The directory is replaced as a whole: an input inside it would go with it.
            check_output("--out", &out, &inputs, std::slice::from_ref(&out))?;
            let sparse = glomesh::io::colmap_model::read_model(&model)?;
            // Before the GPU context: a camera that cannot be rendered is bad input.
            glomesh::splat::render_views::check_renderable(&sparse)
                .map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
            let gaussians = match &splats {
                Some(path) => glomesh::splat::ply::read_ply(path)?,
                None => glomesh::splat::init::initial_gaussians(&sparse, &Default::default())?,
            };
            let options = RenderViewsOptions {
                render: glomesh::splat::camera::RenderOptions {
                    background,
                    antialiased,
                    near,
                    ..Default::default()
                },
                depth,
                normals,
                ..Default::default()
            };
            let ctx;
            let mut gpu;
            let mut reference = CpuReference;
            let renderer: &mut dyn glomesh::splat::render_views::FrameRenderer = if cpu {
                &mut reference
            } else {
                ctx = glomesh::gpu::GpuContext::new()?;
                gpu = glomesh::splat::gpu::renderer::GpuFrames {
                    ctx: &ctx,
                    renderer: glomesh::splat::gpu::renderer::GpuRenderer::new(&ctx)?,
                };
                &mut gpu
            };
            let name = renderer.name();
            let views = render_views(&gaussians, &sparse, &out, &options, renderer)?;
            for v in &views {
                println!(
                    "{}  {:.3} s  coverage {:.2}  {}",
                    v.image,
                    v.seconds,
                    v.coverage,
                    v.files
                        .iter()
                        .map(|f| f.display().to_string())
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            println!(
                "{} Gaussians, {} views, {name}",
                gaussians.len(),
                views.len()
            );
        }
        Command::Features(args) => cli::features::run(args)?,
        Command::Mesh(args) => cli::mesh::run(args)?,
        Command::Reconstruct(args) => cli::reconstruct::run(args)?,
        Command::Report(args) => cli::report::run(args)?,
        Command::Train(args) => {
            let matches = matches.subcommand_matches("train").unwrap_or(matches);
            cli::train::run(args, matches)?;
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
                    "features     f32 atomics {}, u64 atomic min/max {}, subgroups {} (size {}..{}), timestamps {}",
                    f.f32_atomics,
                    f.u64_atomic_min_max,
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
    // As every Unix filter does: a closed pipe (`glomesh … | head`) ends the process quietly
    // instead of making `println!` panic. SIG_DFL is the default Rust's runtime replaces.
    #[cfg(unix)]
    // SAFETY: called before any thread exists; resetting a signal's disposition is async-safe.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let matches = Cli::command().get_matches();
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    // Only the commands that create a wgpu instance need it.
    let uses_gpu = matches!(
        cli.command,
        Command::Train(_)
            | Command::Mesh(_)
            | Command::Reconstruct(_)
            | Command::Report(_)
            | Command::GpuInfo { .. }
            | Command::Render { cpu: false, .. }
    );
    // Before any thread exists (see the function's docs for why).
    let _runtime_dir = if uses_gpu {
        glomesh::gpu::runtime_dir::ensure_runtime_dir()
    } else {
        None
    };
    // wgpu probes every backend; on machines without a GL driver its EGL probe logs an error that
    // means nothing when Vulkan is present. RUST_LOG still overrides.
    env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("warn,wgpu_hal::gles=off"),
    )
    .init();
    if let Err(e) = glomesh::io::interrupt::install() {
        eprintln!("warning: Ctrl-C will not remove temporary files: {e}");
    }
    match run(cli, &matches) {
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
