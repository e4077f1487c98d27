//! `glomesh reconstruct`: photos to a mesh in one command ([`glomesh::pipeline`]).

use std::path::PathBuf;

use glomesh::pipeline::config::SetInFile;
use glomesh::pipeline::features::{Extractor, Matching};
use glomesh::pipeline::{Quality, ReconstructConfig, Reconstruction, Stage};

/// A folder of photos to a mesh: features and matches (COLMAP SIFT, or XFeat + LighterGlue with
/// --features xfeat), the global mapper, joint
/// training of splats and poses, the mesh of the splats. Each stage writes OUTPUT/NN-stage/ with a
/// manifest; running the same command again skips the stages that are done and resumes training
/// from its checkpoint; a changed option redoes its stage and the later ones. Writes
/// OUTPUT/mesh.obj, OUTPUT/mesh.glb, OUTPUT/report.html and OUTPUT/config.toml (every effective
/// option; `--config` reads it back). Options: the defaults, then --quality's steps and
/// downscale, then a --config file, then the flags.
#[derive(clap::Args)]
pub struct ReconstructArgs {
    /// Folder of photos (.jpg, .jpeg, .png) of one camera and one size.
    #[arg(value_name = "IMAGES_DIR", required_unless_present = "dump_config")]
    pub images: Option<PathBuf>,
    /// Run directory.
    #[arg(long, value_name = "RUN_DIR", required_unless_present = "dump_config")]
    pub output: Option<PathBuf>,
    /// Training size and length: preview (≈ 200 px, 2,000 steps), default (≈ 400 px, 3,000),
    /// high (full size, 7,000) [default: the config file's, else default].
    #[arg(long, value_enum)]
    pub quality: Option<Quality>,
    /// Features and matcher: colmap (SIFT and COLMAP's matcher on the chosen pairs) or xfeat
    /// (path F: XFeat + LighterGlue on the CPU, as `glomesh features`; weights from
    /// `bash scripts/fetch-xfeat-weights.sh`) [default: the config file's, else colmap].
    #[arg(long, value_enum)]
    pub features: Option<Extractor>,
    /// Image pairs to match (default: colmap exhaustive up to 200 photos and sequential above;
    /// xfeat its [features.xfeat.pairs] mode, retrieval, which the flag sets too). Retrieval:
    /// each photo with its k nearest by VLAD of its own descriptors (k: [features] retrieval_k
    /// for colmap, [features.xfeat.pairs] k for xfeat; 20), plus numbered names' neighbours in
    /// the order of the numbers; every pair while the photos are no more than k + 1.
    #[arg(long, value_enum)]
    pub matching: Option<Matching>,
    /// Options from a TOML file: the layout of OUTPUT/config.toml and of --dump-config, whose
    /// [train], [views] and [init] are `glomesh train --dump-config`'s; missing keys keep their
    /// defaults.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Print the options this run would use as TOML and exit (with IMAGES_DIR, the downscale
    /// --quality picks for its photos).
    #[arg(long)]
    pub dump_config: bool,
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
    /// Object masks, one per photo (`PHOTO.png` as COLMAP names them, or `STEM.png`; grey ≥ 128,
    /// or a cut-out's alpha ≥ 128, is object): features only on the object, and training on the
    /// photos blended onto white with the mask as alpha (implies --white-background), so the
    /// mesh is the object's. For captures whose background does not move with the object (a
    /// turntable, a piece on a plinth). An input like IMAGES_DIR: give it again with --config.
    #[arg(long, value_name = "DIR")]
    pub masks: Option<PathBuf>,
    /// The SfM stage also runs COLMAP's mapper on the same database and compares the two
    /// models (registered images, reprojection error, rotations, wall times):
    /// RUN/02-sfm/compare-colmap.json and a section of the report.
    #[arg(long)]
    pub compare_colmap: bool,
    /// The photos have a white background (renders on white): train and render on white.
    #[arg(long)]
    pub white_background: bool,
    /// Train with the mesh in the loop (`glomesh train --mesh`; `[train.mesh]` in a config).
    #[arg(long)]
    pub mesh: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

impl ReconstructArgs {
    /// The effective options: defaults, --quality's steps and downscale for `photos`, the
    /// --config file, the flags; checked whatever their source.
    fn config(&self, photos: &[(PathBuf, u32, u32)]) -> anyhow::Result<ReconstructConfig> {
        let (mut config, set) = match &self.config {
            Some(path) => ReconstructConfig::read(path)?,
            None => (ReconstructConfig::default(), SetInFile::default()),
        };
        if let Some(quality) = self.quality {
            config.quality = quality;
        }
        config.apply_quality(photos, set);
        if let Some(extractor) = self.features {
            config.features.extractor = extractor;
        }
        if let Some(matching) = self.matching {
            // Path F's pairs are its own option: the flag sets both, so they agree.
            config.features.matching = Some(matching);
            config.features.xfeat.pairs.mode = matching.into();
        }
        // With masks, training reads the photos composited onto white.
        if self.white_background || self.masks.is_some() {
            config.views.background = [1.0; 3];
            config.train.render.background = [1.0; 3];
        }
        config.train.mesh.enabled |= self.mesh;
        if let Some(steps) = self.steps {
            crate::options::at_least_one("steps", steps.into(), "must be at least 1")?;
            config.train.steps = steps;
        }
        // Exact poses stay exact.
        config.train.pose.freeze_all |= self.gt_poses.is_some();
        config.validate()?;
        Ok(config)
    }
}

/// `glomesh reconstruct` (see [`ReconstructArgs`]).
pub fn run(args: ReconstructArgs) -> anyhow::Result<()> {
    if args.dump_config {
        let photos = match &args.images {
            Some(dir) => glomesh::pipeline::features::check_photos(dir)?,
            None => Vec::new(),
        };
        print!("{}", args.config(&photos)?.to_toml());
        return Ok(());
    }
    let (Some(images), Some(output)) = (&args.images, &args.output) else {
        anyhow::bail!("IMAGES_DIR and --output are required (clap checks them)");
    };
    // Bad photos and options are one line before any GPU or COLMAP work.
    if args.gt_poses.is_some() && (args.features.is_some() || args.matching.is_some()) {
        anyhow::bail!("--features, --matching: --gt-poses skips the features stage");
    }
    let photos = glomesh::pipeline::features::check_photos(images)?;
    let config = args.config(&photos)?;
    let mut inputs = vec![("IMAGES_DIR", images.as_path())];
    inputs.extend(args.gt_poses.as_deref().map(|p| ("--gt-poses", p)));
    inputs.extend(args.gt_mesh.as_deref().map(|p| ("--gt-mesh", p)));
    inputs.extend(args.masks.as_deref().map(|p| ("--masks", p)));
    inputs.extend(args.config.as_deref().map(|p| ("--config", p)));
    crate::options::check_output("--output", output, &inputs, &[])?;
    let job = Reconstruction {
        images,
        output,
        config: &config,
        from: args.from,
        gt_poses: args.gt_poses.as_deref(),
        gt_mesh: args.gt_mesh.as_deref(),
        masks: args.masks.as_deref(),
        compare_colmap: args.compare_colmap,
        progress: true,
    };
    let checked = glomesh::pipeline::check(&job)?;
    let _lock = glomesh::io::lock::OutputLock::acquire(output)?;
    let ctx = glomesh::gpu::GpuContext::new()?;
    let report = glomesh::pipeline::run_checked(&ctx, checked)?;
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
