//! `glomesh mesh`: the mesh of a trained run, with its quality report beside it.

use std::path::{Path, PathBuf};

use glomesh::mesh::delaunay::DelaunayBackend;
use glomesh::surface::SurfaceOptions;

fn defaults() -> SurfaceOptions {
    SurfaceOptions::default()
}

/// Which Delaunay `glomesh mesh` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DelaunayChoice {
    Rust,
    Cgal,
}

/// The mesh of a trained run (`glomesh train`'s RUN_DIR): the Gaussians' pivots, their Delaunay
/// tetrahedralization, an SDF fused from the splats' median-depth renders, marching
/// tetrahedra with the edge filter, vertex colours from the splats. Writes OUTPUT (.obj, .glb or
/// .ply) and its quality report beside it (OUTPUT.quality.json, OUTPUT.quality.html). A run
/// trained with `--mesh` also brings the SDF it learned (pivot_sdf.bin): --learned-sdf
/// extracts that one.
#[derive(clap::Args)]
pub struct MeshArgs {
    /// Run directory of `glomesh train` (splats.ply, sparse/, config.toml), or of `glomesh
    /// reconstruct` (its 03-train is meshed).
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// The mesh to write: .obj, .glb or .ply.
    #[arg(long, value_name = "OUT.{obj,glb,ply}")]
    pub output: PathBuf,
    /// Most pivots (9 per Gaussian; the Gaussians of highest opacity are kept). A run's learned
    /// SDF comes with its own budget (`train.mesh.max_pivots`), which is used instead.
    #[arg(long, value_name = "N", default_value_t = defaults().max_pivots)]
    pub max_pivots: usize,
    /// TSDF truncation, fraction of the camera radius.
    #[arg(long, value_name = "F", default_value_t = defaults().truncation)]
    pub truncation: f64,
    /// Remove connected components of fewer faces than this (0: keep all): stray blobs far
    /// from the object would dominate the mean distances.
    #[arg(long, value_name = "N", default_value_t = defaults().min_component_faces)]
    pub min_component_faces: usize,
    /// Close boundary loops of at most this many edges (0: none).
    #[arg(long, value_name = "MAX_EDGES", default_value_t = defaults().fill_holes)]
    pub fill_holes: usize,
    /// Simplify by edge collapse within this fraction of the largest piece's extent
    /// (meshoptimizer's quadric error; 0: off): at 0.001 about 70% fewer faces at the same
    /// accuracy on spot-render (docs/benchmarks.md).
    #[arg(long, value_name = "F", default_value_t = defaults().simplify_error)]
    pub simplify_error: f64,
    /// Keep faces whose crossing edges span empty space (no GOF/MILo edge filter).
    #[arg(long)]
    pub no_edge_filter: bool,
    /// Keep the needles and caps marching tetrahedra make (by default CGAL collapses a needle's
    /// short edge and flips a cap's long one; no vertex moves).
    #[arg(long)]
    pub keep_needles_and_caps: bool,
    /// Delaunay of the pivots: ours, or CGAL's (the reference).
    #[arg(long, value_enum, default_value_t = DelaunayChoice::Rust)]
    pub delaunay: DelaunayChoice,
    /// Extract the SDF the run learned (`train --mesh` writes pivot_sdf.bin) instead of
    /// fusing one from the splats' depth. Not the default: measured on spot-mini, the learned
    /// SDF's mesh is far less accurate than the fused one of the same splats (docs/benchmarks.md).
    #[arg(long)]
    pub learned_sdf: bool,
    /// Print the statistics as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `OUT.quality.EXT` beside `output`.
fn beside(output: &Path, ext: &str) -> PathBuf {
    let mut name = output.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".quality.{ext}"));
    output.with_file_name(name)
}

/// The training run in `run`: `run` itself, or a reconstruct run's `03-train`.
fn training_dir(run: &Path) -> PathBuf {
    let train = run.join(glomesh::pipeline::Stage::Train.dir_name());
    // Without splats of its own, a reconstruct run's error then names 03-train/splats.ply.
    if !run.join("splats.ply").exists() && train.is_dir() {
        train
    } else {
        run.to_path_buf()
    }
}

/// `glomesh mesh` (see [`MeshArgs`]).
pub fn run(args: MeshArgs) -> anyhow::Result<()> {
    use glomesh::mesh::{report, report_html};
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("obj" | "glb" | "ply")) {
        anyhow::bail!(
            "{}: --output must end in .obj, .glb or .ply",
            args.output.display()
        );
    }
    let options = SurfaceOptions {
        max_pivots: args.max_pivots,
        truncation: args.truncation,
        min_component_faces: args.min_component_faces,
        fill_holes: args.fill_holes,
        simplify_error: args.simplify_error,
        edge_filter: !args.no_edge_filter,
        remove_needles_and_caps: !args.keep_needles_and_caps,
        delaunay: match args.delaunay {
            DelaunayChoice::Rust => DelaunayBackend::Rust,
            DelaunayChoice::Cgal => DelaunayBackend::Cgal,
        },
        ..Default::default()
    };
    glomesh::pipeline::config::validate_surface(&options)
        .map_err(|e| anyhow::anyhow!(e.as_flag()))?;
    let run_dir = training_dir(&args.run);
    // The mesh must not replace what it is made from (splats.ply, the model, the config).
    let inputs: Vec<(&'static str, PathBuf)> = [
        ("splats.ply", "splats.ply"),
        ("sparse", "sparse"),
        ("config.toml", "config.toml"),
    ]
    .into_iter()
    .map(|(label, name)| (label, run_dir.join(name)))
    .collect();
    let inputs: Vec<(&'static str, &Path)> =
        inputs.iter().map(|(l, p)| (*l, p.as_path())).collect();
    let written = [beside(&args.output, "json"), beside(&args.output, "html")];
    crate::options::check_output("--output", &args.output, &inputs, &written)?;
    // Before the work, not after it: a directory that cannot be made fails now.
    if let Some(parent) = args.output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| anyhow::anyhow!("--output {}: {e}", parent.display()))?;
    }
    let run = glomesh::surface::run_dir::read_run_dir(&run_dir)?;
    let ctx = glomesh::gpu::GpuContext::new()?;
    let mut frames = glomesh::splat::gpu::renderer::GpuFrames {
        ctx: &ctx,
        renderer: glomesh::splat::gpu::renderer::GpuRenderer::new(&ctx)?,
    };
    let learned = match (&run.pivot_sdf, args.learned_sdf) {
        (Some(logits), true) => Some(logits.as_slice()),
        (None, true) => anyhow::bail!(
            "--learned-sdf: {} has no {} (train it with --mesh)",
            args.run.display(),
            glomesh::surface::pivot_sdf::FILE_NAME
        ),
        (_, false) => None,
    };
    let mut options = options;
    if learned.is_some() {
        // The learned values belong to pivots placed with the run's budget (its subset
        // correction of the scales), so the extraction uses that budget.
        options.max_pivots = run.config.train.mesh.max_pivots;
    }
    let (mesh, stats) = glomesh::surface::extract_surface_with(
        &run.gaussians,
        &run.views,
        &run.render,
        &mut frames,
        &options,
        learned,
    )?;
    glomesh::mesh::write_mesh(&args.output, &mesh)?;
    let quality_options = glomesh::mesh::QualityOptions {
        gaussian_count: Some(run.gaussians.len()),
        ..Default::default()
    };
    let doc = report::QualityDocument::new(
        &args.output,
        glomesh::mesh::quality_report(&mesh, &quality_options),
    );
    let json = serde_json::to_vec_pretty(&doc)?;
    glomesh::io::write_atomic(&beside(&args.output, "json"), &json)?;
    report_html::write_quality_html(beside(&args.output, "html"), &doc, &mesh, &quality_options)?;
    if args.json {
        // What it did and the options it did it with (the pivots' Delaunay is in the flags).
        #[derive(serde::Serialize)]
        struct Printed<'a> {
            #[serde(flatten)]
            stats: &'a glomesh::surface::SurfaceStats,
            options: &'a SurfaceOptions,
        }
        let printed = Printed {
            stats: &stats,
            options: &options,
        };
        println!("{}", serde_json::to_string_pretty(&printed)?);
    } else {
        println!(
            "{}: {} vertices, {} faces ({:.2} per Gaussian) from {} of {} Gaussians, {} pivots, \
             {} tets, {} views; {} faces filtered",
            args.output.display(),
            stats.vertices,
            stats.faces,
            stats.faces_per_gaussian,
            stats.gaussians_used,
            stats.gaussians,
            stats.pivots,
            stats.tets,
            stats.views,
            stats.faces_filtered
        );
        println!("{}", clean_up_line(&stats, &options));
        println!("quality {}", beside(&args.output, "html").display());
    }
    Ok(())
}

/// What the clean-up after marching tets did, in one line.
fn clean_up_line(stats: &glomesh::surface::SurfaceStats, options: &SurfaceOptions) -> String {
    let mut parts = vec![format!(
        "{} faces from marching tets",
        stats.faces_marching_tets
    )];
    if options.min_component_faces > 0 {
        parts.push(format!(
            "{} in pieces under {} faces dropped",
            stats.faces_in_small_components, options.min_component_faces
        ));
    }
    let simplify = &stats.simplify;
    if options.simplify_error > 0.0 {
        parts.push(format!(
            "simplified {} → {} faces",
            simplify.faces_before, simplify.faces_after
        ));
    }
    let holes = stats.holes_filled + simplify.holes_filled;
    let fill = &stats.fill;
    let open = fill.skipped_too_long
        + fill.skipped_self_overlapping
        + fill.skipped_non_manifold
        + fill.skipped_existing_edge
        + fill.skipped_self_intersecting;
    parts.push(if options.fill_holes > 0 && open > 0 {
        format!(
            "{holes} holes of up to {} edges closed, {open} left open ({} longer, {} not flat, \
             {} pinched, {} would repeat an edge, {} would cross the surface)",
            options.fill_holes,
            fill.skipped_too_long,
            fill.skipped_self_overlapping,
            fill.skipped_non_manifold,
            fill.skipped_existing_edge,
            fill.skipped_self_intersecting
        )
    } else if options.fill_holes > 0 {
        format!("{holes} holes of up to {} edges closed", options.fill_holes)
    } else {
        format!("holes left open (--fill-holes 0; {holes} closed after simplifying)")
    });
    let repair = &stats.repair;
    if options.remove_needles_and_caps {
        parts.push(match &repair.skipped {
            Some(why) => format!("needles and caps kept: {why}"),
            None => format!(
                "needles and caps removed ({} → {} faces{})",
                repair.faces_before,
                repair.faces_after,
                if repair.converged {
                    ""
                } else {
                    "; some could be neither collapsed nor flipped"
                }
            ),
        });
    }
    format!("clean-up: {}", parts.join("; "))
}
