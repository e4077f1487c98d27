//! `glomesh reconstruct`: photos to a mesh in one command ([`glomesh::pipeline`]).

use std::path::PathBuf;

use glomesh::pipeline::features::Matching;
use glomesh::pipeline::{Quality, ReconstructConfig, Reconstruction, Stage};

/// A folder of photos to a mesh: COLMAP SIFT features and matches, the global mapper, joint
/// training of splats and poses, the mesh of the splats. Each stage writes OUTPUT/NN-stage/ with a
/// manifest; running the same command again skips the stages that are done and resumes training
/// from its checkpoint. Writes OUTPUT/mesh.obj, OUTPUT/mesh.glb and OUTPUT/config.toml.
#[derive(clap::Args)]
pub struct ReconstructArgs {
    /// Folder of photos (.jpg, .jpeg, .png) of one camera and one size.
    #[arg(value_name = "IMAGES_DIR")]
    pub images: PathBuf,
    /// Run directory.
    #[arg(long, value_name = "RUN_DIR")]
    pub output: PathBuf,
    /// Training size and length.
    #[arg(long, value_enum, default_value_t = Quality::Default)]
    pub quality: Quality,
    /// Image pairs to match (default: exhaustive up to 200 photos, sequential above).
    #[arg(long, value_enum)]
    pub matching: Option<Matching>,
    /// Options from a TOML file (the layout of OUTPUT/config.toml).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Rerun from this stage on even if its manifest matches.
    #[arg(long, value_enum)]
    pub from: Option<Stage>,
    /// Optimizer steps (default: from --quality).
    #[arg(long)]
    pub steps: Option<u32>,
    /// Poses of the photos (a COLMAP model directory, e.g. of renders): no features or SfM,
    /// the poses stay fixed; a model without points starts from random Gaussians.
    #[arg(long, value_name = "MODEL")]
    pub gt_poses: Option<PathBuf>,
    /// The true surface (.obj, .ply, .off, .glb): measure the mesh against it (05-eval).
    #[arg(long, value_name = "MESH")]
    pub gt_mesh: Option<PathBuf>,
    /// The photos have a white background (renders on white): train and render on white.
    #[arg(long)]
    pub white_background: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `glomesh reconstruct` (see [`ReconstructArgs`]).
pub fn run(args: ReconstructArgs) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            toml::from_str::<ReconstructConfig>(&text)
                .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))?
        }
        None => ReconstructConfig::default(),
    };
    config.quality = args.quality;
    if args.matching.is_some() {
        config.features.matching = args.matching;
    }
    if args.white_background {
        config.train.views.background = [1.0; 3];
        config.train.train.render.background = [1.0; 3];
    }
    if let Some(steps) = args.steps {
        crate::options::at_least_one("steps", steps.into(), "must be at least 1")?;
        config.train.train.steps = steps;
    }
    // Bad photos are one line before any GPU or COLMAP work.
    glomesh::pipeline::features::check_photos(&args.images)?;
    let mut inputs = vec![("IMAGES_DIR", args.images.as_path())];
    inputs.extend(args.gt_poses.as_deref().map(|p| ("--gt-poses", p)));
    inputs.extend(args.gt_mesh.as_deref().map(|p| ("--gt-mesh", p)));
    crate::options::check_output("--output", &args.output, &inputs, &[])?;
    let _lock = glomesh::io::lock::OutputLock::acquire(&args.output)?;
    let ctx = glomesh::gpu::GpuContext::new()?;
    let job = Reconstruction {
        images: &args.images,
        output: &args.output,
        config: &config,
        from: args.from,
        gt_poses: args.gt_poses.as_deref(),
        gt_mesh: args.gt_mesh.as_deref(),
        progress: true,
    };
    let report = glomesh::pipeline::reconstruct(&ctx, &job)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    for (stage, seconds, skipped) in &report.stages {
        let what = if *skipped { "done before" } else { "ran" };
        println!("{stage:<12} {what:<11} {seconds:>7.1} s");
    }
    println!(
        "{} of {} photos registered; held-out PSNR {:.2} dB; mesh {} vertices, {} faces",
        report.registered_images,
        report.photos,
        report.held_out_psnr,
        report.vertices,
        report.faces
    );
    if let Some(a) = &report.accuracy {
        println!(
            "against {}: Chamfer {:.3}% of the GT diagonal (accuracy {:.3}%, completeness \
             {:.3}%), F-score {:.3} at {:.1}%",
            a.gt,
            100.0 * a.chamfer,
            100.0 * a.accuracy.fraction_of_diagonal.mean,
            100.0 * a.completeness.fraction_of_diagonal.mean,
            a.fscore,
            100.0 * a.tau
        );
    }
    println!("mesh     {}", report.mesh_obj.display());
    println!("mesh     {}", report.mesh_glb.display());
    println!("quality  {}", report.quality_html.display());
    println!("report   {}", report.report_html.display());
    Ok(())
}
