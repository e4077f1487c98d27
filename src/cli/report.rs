//! `glomesh report`: the HTML page of a reconstruct run.

use std::path::PathBuf;

/// Writes RUN/report.html, one self-contained page about a `glomesh reconstruct` run: photo
/// thumbnails, cameras and sparse points from above and from the side, held-out photos beside
/// their renders, depth and normal maps, the mesh shaded and as wireframe (degenerate faces red),
/// PSNR curves, the quality and training tables, time per stage and peak memory.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// Run directory of `glomesh reconstruct`.
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// The photos the run was made from (default: the folder its manifests record).
    #[arg(long, value_name = "IMAGES_DIR")]
    pub images: Option<PathBuf>,
}

/// `glomesh report` (see [`ReportArgs`]).
pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let images = match args.images {
        Some(images) => images,
        None => glomesh::pipeline::run_images(&args.run).ok_or_else(|| {
            anyhow::anyhow!(
                "--run {}: no stage manifest names the photos' folder (not a reconstruct run, \
                 or made by an older glomesh); pass --images",
                args.run.display()
            )
        })?,
    };
    let ctx = glomesh::gpu::GpuContext::new()?;
    let path = glomesh::report::write_run_report(&ctx, &args.run, &images)?;
    println!("report   {}", path.display());
    Ok(())
}
