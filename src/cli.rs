//! The command line's arguments (clap): one variant per subcommand, with their checks.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

pub mod features;
pub mod mesh;
pub mod reconstruct;
pub mod report;
pub mod train;

#[derive(Parser)]
#[command(
    name = "glomesh",
    version,
    about = "Photos to lean, clean, measured meshes"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Which mapper `glomesh sfm` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MapperChoice {
    Auto,
    Global,
    Incremental,
}

#[derive(Subcommand)]
pub enum Command {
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
    /// Mesh accuracy against a ground-truth mesh: accuracy (mesh -> GT), completeness (GT ->
    /// mesh), Chamfer and F-score at tau, on uniform surface samples; distances relative to the
    /// GT bounding-box diagonal (in % in the text, as fractions in --json).
    EvalMesh {
        /// The mesh to evaluate (OBJ, PLY, OFF, glTF).
        mesh: PathBuf,
        /// The ground-truth mesh (Chamfer and F-score).
        #[arg(long, value_name = "GT_MESH", required_unless_present = "run")]
        gt: Option<PathBuf>,
        /// A training run whose held-out views the vertex-coloured mesh is rendered from
        /// (mesh-NVS, MILo's metric: PSNR against the held-out photos); needs --images.
        #[arg(long, value_name = "RUN_DIR", requires = "images")]
        run: Option<PathBuf>,
        /// The run's photos (for --run).
        #[arg(long, value_name = "DIR", requires = "run")]
        images: Option<PathBuf>,
        /// F-score threshold as a fraction of the GT bounding-box diagonal (0.01 = 1%).
        #[arg(long, default_value_t = 0.01)]
        tau: f64,
        /// Surface samples per mesh.
        #[arg(long, value_name = "N", default_value_t = 100_000)]
        samples: usize,
        /// Seed of the surface samples.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Global SfM (GLOMAP's pipeline) from a COLMAP database: writes the model to OUTPUT/0
    /// (binary, like `colmap mapper`), OUTPUT/0-txt with --text, and OUTPUT/sfm.json.
    Sfm {
        /// COLMAP `database.db` with keypoints and (verified) matches.
        #[arg(long, value_name = "DB")]
        database: PathBuf,
        /// Photos, to colour the points (grey without).
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        output: PathBuf,
        /// Also write the model as text into OUTPUT/0-txt.
        #[arg(long)]
        text: bool,
        /// Print sfm.json's statistics instead of the summary.
        #[arg(long)]
        json: bool,
        /// `auto`: global, with the incremental fallback when the global stages hold under 75%
        /// of the images (or positioning does not converge); `global` or `incremental` forces
        /// one (`incremental` is young: on fixtures/lund-mini it registers 4 of 12 images).
        #[arg(long, value_enum, default_value_t = MapperChoice::Auto)]
        mapper: MapperChoice,
    },
    /// Retrieval pairs of a COLMAP database's images, as COLMAP's match list: each image with
    /// its K nearest by VLAD of its own descriptors (e.g. the SIFT of COLMAP's
    /// feature_extractor), plus OVERLAP neighbours in the order of the numbers where the names
    /// are numbered; every pair while the images are no more than K + 1. Then `colmap matches_importer
    /// --database_path DB --match_list_path PAIRS.txt --match_type pairs` matches just those:
    /// COLMAP's vocab_tree_matcher without a vocabulary-tree file.
    Pairs {
        /// COLMAP `database.db` with descriptors.
        #[arg(long, value_name = "DB")]
        database: PathBuf,
        /// The match list to write (one `NAME1 NAME2` line per pair; an older one is replaced).
        #[arg(long, value_name = "PAIRS.txt")]
        output: PathBuf,
        /// Nearest images per image (GloSplat-F's k = 20).
        #[arg(long, default_value_t = 20)]
        k: usize,
        /// Following images per image, in the order of their numbers, where the names are
        /// numbered (COLMAP's sequential overlap, 10; 0: none).
        #[arg(long, default_value_t = 10)]
        overlap: usize,
    },
    /// Triangulate a database's verified matches with a model's fixed cameras and poses (COLMAP's
    /// `point_triangulator`): writes OUTPUT (binary model with tracks), OUTPUT-txt with --text.
    /// Images are matched by name.
    Triangulate {
        /// COLMAP `database.db` with keypoints and verified matches.
        #[arg(long, value_name = "DB")]
        database: PathBuf,
        /// Sparse model directory (bin or txt) whose cameras and poses are kept.
        #[arg(long, value_name = "SPARSE_DIR")]
        model: PathBuf,
        /// Output model directory.
        #[arg(long, value_name = "DIR")]
        output: PathBuf,
        /// Photos, to colour the points (grey without).
        #[arg(long, value_name = "DIR")]
        images: Option<PathBuf>,
        /// Observations farther from their keypoint are dropped, pixels (COLMAP's 4; raise it
        /// for perturbed poses).
        #[arg(long, value_name = "PX", default_value_t = 4.0)]
        max_reprojection_error: f64,
        /// Points with a smaller largest ray angle are dropped, degrees (COLMAP's 1.5).
        #[arg(long, value_name = "DEG", default_value_t = 1.5)]
        min_triangulation_angle: f64,
        /// Also write the model as text into OUTPUT-txt.
        #[arg(long)]
        text: bool,
        /// Print the statistics as JSON instead of the summary.
        #[arg(long)]
        json: bool,
    },
    /// Map a database with `glomesh sfm` and with COLMAP 3.8's `mapper` (same run, a copy of the
    /// database), and print one table: models, wall times, pose agreement; with --gt, both
    /// against the ground truth, and ours on the images COLMAP registered too when it registered
    /// fewer (the like-for-like line).
    CompareColmap {
        /// A COLMAP database with verified matches (not modified; COLMAP maps a copy).
        #[arg(long, value_name = "DB")]
        database: PathBuf,
        /// The database's images (COLMAP reads them to colour its points).
        #[arg(long, value_name = "DIR")]
        images: PathBuf,
        /// Ground truth to compare both against: a COLMAP sparse model directory or a NeRF
        /// `transforms*.json` (camera-to-world in OpenGL axes).
        #[arg(long, value_name = "MODEL|JSON")]
        gt: Option<PathBuf>,
        /// One extra `colmap mapper` argument (repeat), e.g. `--colmap-arg=--Mapper.tri_min_angle=0.5`.
        #[arg(long = "colmap-arg", value_name = "ARG", allow_hyphen_values = true)]
        colmap_args: Vec<String>,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Render splats from every camera of a COLMAP model (PINHOLE / SIMPLE_PINHOLE) to PNGs:
    /// `<image>.png`, with --depth `<image>.depth.png` (median depth, colour-mapped) and with
    /// --normals `<image>.normal.png` (camera-frame normals).
    Render {
        /// 3DGS PLY splats; without it, one Gaussian per model point (the training init).
        #[arg(long, value_name = "X.ply")]
        splats: Option<PathBuf>,
        /// Sparse model directory (cameras and poses; points for the init).
        #[arg(long, value_name = "SPARSE_DIR")]
        model: PathBuf,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        #[arg(long)]
        depth: bool,
        #[arg(long)]
        normals: bool,
        /// Use the f64 CPU reference renderer (slow) instead of the GPU.
        #[arg(long)]
        cpu: bool,
        /// Background colour, e.g. `1,1,1` for white.
        #[arg(long, value_name = "R,G,B", value_parser = parse_rgb, default_value = "0,0,0")]
        background: [f64; 3],
        /// gsplat's anti-aliased mode (Mip-Splatting opacity compensation).
        #[arg(long)]
        antialiased: bool,
        /// Gaussians nearer than this (camera-frame depth, scene units) are culled.
        #[arg(long, default_value_t = 0.01)]
        near: f64,
    },
    Features(features::FeaturesArgs),
    #[command(long_about = None)]
    Train(train::TrainArgs),
    #[command(long_about = None)]
    Mesh(mesh::MeshArgs),
    #[command(long_about = None)]
    Reconstruct(reconstruct::ReconstructArgs),
    #[command(long_about = None)]
    Report(report::ReportArgs),
    /// Show the GPU adapter wgpu picks (override with GLOMESH_ADAPTER / WGPU_BACKEND), its
    /// features and limits.
    GpuInfo {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// `R,G,B` with each in [0, 1].
fn parse_rgb(text: &str) -> Result<[f64; 3], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{v:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match values[..] {
        [r, g, b] if values.iter().all(|v| (0.0..=1.0).contains(v)) => Ok([r, g, b]),
        _ => Err(format!("expected R,G,B in [0, 1], got {text:?}")),
    }
}
