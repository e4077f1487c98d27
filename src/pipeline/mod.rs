//! `glomesh reconstruct`: a folder of photos to a mesh, as stages that each write into
//! `RUN/NN-stage/` with a `manifest.json` (the hash of its inputs and options, its timings).
//! A stage whose manifest matches and whose files are intact is skipped, so a killed run resumes
//! at the stage it stopped in (training resumes from its checkpoint); a changed option redoes its
//! stage and every later one from empty directories, as does `from`.
//!
//! 1. `01-features`: COLMAP SIFT + matching, or path F's XFeat + LighterGlue ([`features`]),
//!    into `database.db`;
//! 2. `02-sfm`: the global mapper into `0/`;
//! 3. `03-train`: joint training (`glomesh train`'s run directory);
//! 4. `04-mesh`: the surface of the trained splats ([`crate::surface`]), with its quality report;
//! 5. `05-eval` (with a GT mesh): Chamfer and F-score of the mesh ([`crate::eval::mesh_accuracy`]).
//!
//! With GT poses (a COLMAP model of the photos, e.g. of renders), the features stage is skipped,
//! the model is the SfM stage's output and training keeps the poses fixed; a model without
//! points starts from random Gaussians.
//!
//! The mesh is also copied to `RUN/mesh.obj` and `RUN/mesh.glb`, the run is drawn in
//! `RUN/report.html` ([`crate::report`]); `RUN/config.toml` holds the effective config
//! ([`config`]).

pub mod config;
pub mod features;
pub mod manifest;
pub mod masks;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

pub use config::{Quality, ReconstructConfig};

use crate::gpu::GpuContext;
use crate::surface::SurfaceOptions;
use features::FeatureError;
use manifest::Manifest;

/// The stages, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum Stage {
    Features,
    Sfm,
    Train,
    Mesh,
    Eval,
}

impl Stage {
    pub const ALL: [Stage; 5] = [
        Stage::Features,
        Stage::Sfm,
        Stage::Train,
        Stage::Mesh,
        Stage::Eval,
    ];

    pub fn dir_name(self) -> &'static str {
        match self {
            Self::Features => "01-features",
            Self::Sfm => "02-sfm",
            Self::Train => "03-train",
            Self::Mesh => "04-mesh",
            Self::Eval => "05-eval",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ReconstructError {
    #[error(transparent)]
    Features(#[from] FeatureError),
    #[error(transparent)]
    Db(#[from] crate::io::colmap_db::DbError),
    #[error(transparent)]
    Sfm(#[from] crate::sfm::SfmError),
    #[error(transparent)]
    SfmOutput(#[from] crate::sfm::output::OutputError),
    #[error(transparent)]
    CompareColmap(#[from] crate::sfm::compare_colmap::CompareError),
    #[error(transparent)]
    Train(#[from] crate::train::run::TrainRunError),
    #[error(transparent)]
    RunDir(#[from] crate::surface::run_dir::RunDirError),
    #[error(transparent)]
    Surface(#[from] crate::surface::SurfaceError),
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error(transparent)]
    Model(#[from] crate::io::colmap_model::ModelError),
    #[error(transparent)]
    Image(#[from] crate::io::images::ImageError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    Splat(#[from] crate::splat::gpu::error::SplatGpuError),
    #[error(transparent)]
    Manifest(#[from] manifest::ManifestError),
    #[error(transparent)]
    Accuracy(#[from] crate::eval::mesh_accuracy::MeshAccuracyError),
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    #[error(transparent)]
    Config(#[from] config::BadValue),
    #[error("--gt-mesh {}: {message}", path.display())]
    GtMesh { path: PathBuf, message: String },
    /// Two inputs that cannot go together, and why.
    #[error("{0}")]
    Conflict(&'static str),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReconstructError + '_ {
    move |source| ReconstructError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a reconstruction made.
#[derive(Clone, Debug, Serialize)]
pub struct ReconstructReport {
    /// `RUN/report.html`: the whole run in pictures ([`crate::report`]).
    pub report_html: PathBuf,
    pub mesh_obj: PathBuf,
    pub mesh_glb: PathBuf,
    pub quality_html: PathBuf,
    pub registered_images: usize,
    pub photos: usize,
    pub held_out_psnr: f64,
    pub vertices: usize,
    pub faces: usize,
    /// Against the GT mesh, when one was given.
    pub accuracy: Option<crate::eval::mesh_accuracy::MeshAccuracyReport>,
    /// Per stage: `(name, seconds, skipped because its manifest matched)`.
    pub stages: Vec<(String, f64, bool)>,
}

/// The SfM stage's comparison with COLMAP's mapper (with [`Reconstruction::compare_colmap`]).
pub const COMPARE_COLMAP_JSON: &str = "compare-colmap.json";

/// The job: photos in, run directory out.
pub struct Reconstruction<'a> {
    pub images: &'a Path,
    pub output: &'a Path,
    pub config: &'a ReconstructConfig,
    /// Rerun this stage and every later one even if their manifests match.
    pub from: Option<Stage>,
    /// Poses of the photos (a COLMAP model directory): no features, no SfM, poses fixed.
    pub gt_poses: Option<&'a Path>,
    /// The true surface: the eval stage measures the mesh against it.
    pub gt_mesh: Option<&'a Path>,
    /// Object masks of the photos: features only on the object ([`masks`]).
    pub masks: Option<&'a Path>,
    /// The SfM stage also maps the database with COLMAP's mapper and compares the two
    /// (`02-sfm/compare-colmap.json`, a section of the report).
    pub compare_colmap: bool,
    pub progress: bool,
}

/// A job whose inputs and options [`check`] found sound: the photos, with their sizes.
pub struct Checked<'j, 'a> {
    job: &'j Reconstruction<'a>,
    photos: Vec<(PathBuf, u32, u32)>,
}

/// Checks everything that can be checked before anything is written or a GPU is opened: the
/// photos, masks, options, the chosen features path (COLMAP found, or path F's weights), the
/// exact poses and the GT mesh. One line each.
pub fn check<'j, 'a>(job: &'j Reconstruction<'a>) -> Result<Checked<'j, 'a>, ReconstructError> {
    if job.gt_poses.is_some() {
        if job.masks.is_some() {
            let why = "--masks: --gt-poses skips the features stage, which the masks are for";
            return Err(ReconstructError::Conflict(why));
        }
        if job.compare_colmap {
            let why = "--compare-colmap: --gt-poses skips the SfM stage that it compares";
            return Err(ReconstructError::Conflict(why));
        }
    }
    let photos = features::check_photos(job.images)?;
    if let Some(dir) = job.masks {
        masks::check_masks(dir, &photos)?;
    }
    job.config.validate()?;
    match job.gt_poses {
        Some(gt) => drop(crate::io::colmap_model::read_model(gt)?),
        None => features::check_extractor(&job.config.features, &photos, job.compare_colmap)?,
    }
    if let Some(gt) = job.gt_mesh {
        crate::mesh::read_mesh(gt).map_err(|e| ReconstructError::GtMesh {
            path: gt.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    Ok(Checked { job, photos })
}

/// [`check`]s the job, then [`run_checked`].
pub fn reconstruct(
    ctx: &GpuContext,
    job: &Reconstruction<'_>,
) -> Result<ReconstructReport, ReconstructError> {
    run_checked(ctx, check(job)?)
}

/// Runs every stage whose manifest does not match or whose files are not intact, and every
/// stage after one that ran (module docs), of a job that [`check`] passed.
pub fn run_checked(
    ctx: &GpuContext,
    checked: Checked<'_, '_>,
) -> Result<ReconstructReport, ReconstructError> {
    let Checked { job, photos } = checked;
    std::fs::create_dir_all(job.output).map_err(io_err(job.output))?;
    let config_path = job.output.join("config.toml");
    crate::io::write_atomic(&config_path, job.config.to_toml().as_bytes())
        .map_err(io_err(&config_path))?;
    let mut chain = manifest::photo_list_hash(&photos);
    let mut stages = Vec::new();
    let mut summary = StageSummary::default();
    // A stage that ran may have made other outputs (COLMAP, thread timing): the later stages
    // are redone from them.
    let mut redo_rest = false;
    for stage in Stage::ALL {
        if stage == Stage::Eval && job.gt_mesh.is_none() {
            continue;
        }
        let dir = job.output.join(stage.dir_name());
        let options = stage_options(job, stage);
        let inputs = manifest::chain_hash(chain, &options);
        let forced = redo_rest || job.from.is_some_and(|from| stage >= from);
        let current = !forced
            && Manifest::read(&dir).is_some_and(|m| m.matches(inputs) && m.outputs_intact(&dir));
        let start = Instant::now();
        if current {
            summary.read_back(stage, &dir)?;
        } else {
            // Only a stage of these very inputs that was killed half-way keeps its files (so
            // training resumes from its checkpoint); any other starts from an empty directory.
            if dir.exists() && (forced || !Manifest::started_with(&dir, inputs)) {
                std::fs::remove_dir_all(&dir).map_err(io_err(&dir))?;
            }
            std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
            Manifest::remove(&dir)?;
            Manifest::mark_started(&dir, inputs)?;
            run_stage(ctx, job, stage, &dir, &photos, &mut summary)?;
            let seconds = start.elapsed().as_secs_f64();
            Manifest::new(
                &dir,
                stage.dir_name(),
                inputs,
                &options,
                seconds,
                job.images,
            )?
            .write(&dir)?;
            redo_rest = true;
        }
        stages.push((
            stage.dir_name().to_string(),
            start.elapsed().as_secs_f64(),
            current,
        ));
        chain = inputs;
    }
    let mesh_dir = job.output.join(Stage::Mesh.dir_name());
    let (obj, glb) = (job.output.join("mesh.obj"), job.output.join("mesh.glb"));
    for (from, to) in [
        (mesh_dir.join("mesh.obj"), &obj),
        (mesh_dir.join("mesh.glb"), &glb),
    ] {
        let bytes = std::fs::read(&from).map_err(io_err(&from))?;
        crate::io::write_atomic(to, &bytes).map_err(io_err(to))?;
    }
    let report_html = crate::report::write_run_report(ctx, job.output, job.images)?;
    Ok(ReconstructReport {
        report_html,
        mesh_obj: obj,
        mesh_glb: glb,
        quality_html: mesh_dir.join("mesh.obj.quality.html"),
        registered_images: summary.registered,
        photos: photos.len(),
        held_out_psnr: summary.psnr,
        vertices: summary.vertices,
        faces: summary.faces,
        accuracy: summary.accuracy,
        stages,
    })
}

/// The photos' folder of the reconstruct run in `run`, from its stages' manifests.
pub fn run_images(run: &Path) -> Option<PathBuf> {
    Stage::ALL
        .iter()
        .find_map(|stage| Manifest::read(&run.join(stage.dir_name()))?.images)
}

/// Figures the report takes from the stages (run now or read back from their outputs).
#[derive(Default)]
struct StageSummary {
    registered: usize,
    psnr: f64,
    vertices: usize,
    faces: usize,
    accuracy: Option<crate::eval::mesh_accuracy::MeshAccuracyReport>,
}

impl StageSummary {
    fn read_back(&mut self, stage: Stage, dir: &Path) -> Result<(), ReconstructError> {
        match stage {
            Stage::Sfm => {
                self.registered = crate::io::colmap_model::read_model(dir.join("0"))?
                    .images
                    .len();
            }
            Stage::Train => {
                let text = std::fs::read(dir.join("metrics.json")).unwrap_or_default();
                let metrics: serde_json::Value = serde_json::from_slice(&text).unwrap_or_default();
                self.psnr = metrics["held_out"]["mean_psnr"]
                    .as_f64()
                    .unwrap_or(f64::NAN);
            }
            Stage::Mesh => {
                let mesh = crate::mesh::read_mesh(dir.join("mesh.obj"))?;
                (self.vertices, self.faces) = (mesh.positions.len(), mesh.faces.len());
            }
            Stage::Eval => {
                let text = std::fs::read(dir.join("accuracy.json")).unwrap_or_default();
                self.accuracy = serde_json::from_slice(&text).ok();
            }
            Stage::Features => {}
        }
        Ok(())
    }
}

/// The options that shape `stage`'s output (what its manifest hashes).
fn stage_options(job: &Reconstruction<'_>, stage: Stage) -> serde_json::Value {
    fn json(value: &impl Serialize) -> serde_json::Value {
        serde_json::to_value(value).unwrap_or(serde_json::Value::Null)
    }
    let config = job.config;
    match (stage, job.gt_poses) {
        (Stage::Features, Some(_)) => serde_json::Value::Null,
        (Stage::Features, None) => match job.masks {
            None => features::options_in_effect(&config.features),
            Some(masks) => serde_json::json!({
                "features": features::options_in_effect(&config.features),
                "masks": manifest::mask_list_hash(masks),
                "outputs": ["masks", features::PHOTOS_ON_WHITE],
            }),
        },
        (Stage::Sfm, gt) if job.compare_colmap => serde_json::json!({
            "gt_poses": json(&gt),
            "compare_colmap": true,
        }),
        (Stage::Sfm, gt) => json(&gt),
        (Stage::Train, gt) => json(&train_config(config, gt.is_some())),
        (Stage::Mesh, _) => json(&config.surface),
        (Stage::Eval, _) => json(&(job.gt_mesh, eval_options())),
    }
}

/// The eval stage's options: eval-mesh's defaults.
fn eval_options() -> crate::eval::mesh_accuracy::MeshAccuracyOptions {
    Default::default()
}

/// The training config of a reconstruction: GT poses stay fixed.
pub fn train_config(
    config: &ReconstructConfig,
    gt_poses: bool,
) -> crate::train::config::TrainConfig {
    let mut train = config.train_config();
    train.train.pose.freeze_all |= gt_poses;
    train
}

fn run_stage(
    ctx: &GpuContext,
    job: &Reconstruction<'_>,
    stage: Stage,
    dir: &Path,
    photos: &[(PathBuf, u32, u32)],
    summary: &mut StageSummary,
) -> Result<(), ReconstructError> {
    let stage_dir = |s: Stage| job.output.join(s.dir_name());
    match stage {
        Stage::Features if job.gt_poses.is_some() => {}
        Stage::Sfm if job.gt_poses.is_some() => {
            let gt = job.gt_poses.unwrap_or(dir);
            let model = crate::io::colmap_model::read_model(gt)?;
            let out = dir.join("0");
            std::fs::create_dir_all(&out).map_err(io_err(&out))?;
            let format = crate::io::colmap_model::ModelFormat::Binary;
            crate::io::colmap_model::write_model(&out, &model, format)?;
            summary.registered = model.images.len();
        }
        Stage::Features => {
            features::extract_and_match(
                job.images,
                job.masks,
                dir,
                photos,
                &job.config.features,
                job.progress,
            )?;
        }
        Stage::Sfm => {
            let db_path = stage_dir(Stage::Features).join("database.db");
            let db = crate::io::colmap_db::ColmapDatabase::open(&db_path)?;
            let progress = if job.progress {
                crate::sfm::Progress::Stderr
            } else {
                crate::sfm::Progress::Hidden
            };
            let options = crate::sfm::SfmOptions::default();
            let mut result = if job.compare_colmap {
                drop(db);
                let compare = crate::sfm::compare_colmap::CompareOptions {
                    sfm: options,
                    colmap: job.config.features.colmap.clone(),
                    work_dir: Some(dir.join("colmap")),
                    ..Default::default()
                };
                let (comparison, ours) =
                    crate::sfm::compare_colmap::compare_with_colmap_keeping_ours(
                        &db_path, job.images, None, &compare,
                    )?;
                let path = dir.join(COMPARE_COLMAP_JSON);
                let json = serde_json::to_vec_pretty(&comparison).unwrap_or_default();
                crate::io::write_atomic(&path, &json).map_err(io_err(&path))?;
                ours
            } else {
                crate::sfm::run_global_sfm(&db, &options, progress)?
            };
            crate::sfm::output::colour_points(&mut result.model, job.images)?;
            crate::sfm::output::write_sfm_output(dir, &result, false)?;
            summary.registered = result.model.images.len();
        }
        Stage::Train => summary.psnr = train_stage(ctx, job, dir)?,
        Stage::Mesh => {
            let run = crate::surface::run_dir::read_run_dir(&stage_dir(Stage::Train))?;
            let (vertices, faces) = mesh_stage(ctx, &run, &job.config.surface, dir)?;
            (summary.vertices, summary.faces) = (vertices, faces);
        }
        Stage::Eval => {
            let mesh = stage_dir(Stage::Mesh).join("mesh.obj");
            let gt = job.gt_mesh.unwrap_or(&mesh);
            let report =
                crate::eval::mesh_accuracy::mesh_accuracy_files(&mesh, gt, &eval_options())?;
            let json = serde_json::to_vec_pretty(&report).unwrap_or_default();
            let path = dir.join("accuracy.json");
            crate::io::write_atomic(&path, &json).map_err(io_err(&path))?;
            summary.accuracy = Some(report);
        }
    }
    Ok(())
}

/// Trains into `dir`, resuming from its checkpoint when one is there; returns the held-out PSNR.
fn train_stage(
    ctx: &GpuContext,
    job: &Reconstruction<'_>,
    dir: &Path,
) -> Result<f64, ReconstructError> {
    let config = train_config(job.config, job.gt_poses.is_some());
    let resume = dir.join("checkpoints/latest.ckpt").is_file();
    // With masks, training sees the object on white (the config's background is white then).
    let images = match job.masks {
        Some(_) => job
            .output
            .join(Stage::Features.dir_name())
            .join(features::PHOTOS_ON_WHITE),
        None => job.images.to_path_buf(),
    };
    let run = crate::train::run::TrainRun {
        model: job.output.join(Stage::Sfm.dir_name()).join("0"),
        images,
        output: dir.to_path_buf(),
        options: config.train,
        views: config.views,
        init: config.init,
        resume,
        ground_truth: None,
        progress: job.progress,
    };
    let report = crate::train::run::run_training(ctx, &run)?;
    Ok(report.held_out.mean_psnr)
}

/// Meshes `run` into `dir/mesh.{obj,glb}` with the quality report; returns (vertices, faces).
fn mesh_stage(
    ctx: &GpuContext,
    run: &crate::surface::run_dir::TrainedRun,
    options: &SurfaceOptions,
    dir: &Path,
) -> Result<(usize, usize), ReconstructError> {
    use crate::mesh::{report, report_html};
    let mut frames = crate::splat::gpu::renderer::GpuFrames {
        ctx,
        renderer: crate::splat::gpu::renderer::GpuRenderer::new(ctx)?,
    };
    let (mesh, _) = crate::surface::extract_surface(
        &run.gaussians,
        &run.views,
        &run.render,
        &mut frames,
        options,
    )?;
    let obj = dir.join("mesh.obj");
    crate::mesh::write_obj(&obj, &mesh)?;
    crate::mesh::write_glb(dir.join("mesh.glb"), &mesh)?;
    let quality = crate::mesh::QualityOptions {
        gaussian_count: Some(run.gaussians.len()),
        ..Default::default()
    };
    let doc = report::QualityDocument::new(&obj, crate::mesh::quality_report(&mesh, &quality));
    let json = serde_json::to_vec_pretty(&doc).unwrap_or_default();
    let json_path = dir.join("mesh.obj.quality.json");
    crate::io::write_atomic(&json_path, &json).map_err(io_err(&json_path))?;
    report_html::write_quality_html(dir.join("mesh.obj.quality.html"), &doc, &mesh, &quality)?;
    Ok((mesh.positions.len(), mesh.faces.len()))
}
