//! Our global mapper against COLMAP 3.8's incremental `mapper` on the same database, timed in the
//! same run: model statistics, wall times, and pose agreement (Sim(3)-aligned, SPEC §7) with
//! each other and optionally with a ground-truth model.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde::Serialize;

use crate::eval::{compare_poses, PoseComparison, PoseMetricsOptions};
use crate::geometry::Sim3Error;
use crate::io::colmap_db::{ColmapDatabase, DbError};
use crate::io::colmap_model::{read_model, ModelError, ModelStats, SparseModel};

use super::mapper::{run_global_sfm, Progress, SfmError, SfmOptions};

/// Options for [`compare_with_colmap`].
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// Our mapper's options (default: [`SfmOptions::default`]).
    pub sfm: SfmOptions,
    /// The COLMAP executable (default `colmap`, found on PATH).
    pub colmap: PathBuf,
    /// Extra arguments for `colmap mapper` (default none: COLMAP's defaults), e.g. the
    /// `--Mapper.*` options a hard scene needs.
    pub mapper_args: Vec<String>,
    /// Scratch directory for the database copy and COLMAP's models (default: a new directory in
    /// the system temp dir, removed afterwards).
    pub work_dir: Option<PathBuf>,
    pub pose_metrics: PoseMetricsOptions,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            sfm: SfmOptions::default(),
            colmap: PathBuf::from("colmap"),
            mapper_args: Vec::new(),
            work_dir: None,
            pose_metrics: PoseMetricsOptions::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Database(#[from] DbError),
    #[error(transparent)]
    Sfm(#[from] SfmError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("running {}: {source} (is COLMAP installed? Debian: apt-get install colmap)", program.display())]
    Spawn {
        program: PathBuf,
        source: std::io::Error,
    },
    #[error("colmap mapper failed ({status}): {log}")]
    ColmapFailed { status: String, log: String },
    #[error("{}: colmap mapper wrote no model (last log line: {log})", dir.display())]
    NoColmapModel { dir: PathBuf, log: String },
    #[error("pose alignment ({what}): {source}")]
    Alignment {
        what: &'static str,
        source: Sim3Error,
    },
}

/// One mapper's row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct MapperRow {
    pub stats: ModelStats,
    pub wall_seconds: f64,
}

/// What [`compare_with_colmap`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct ColmapComparison {
    pub database: String,
    pub input_images: usize,
    pub ours: MapperRow,
    pub colmap: MapperRow,
    /// COLMAP's wall time over ours.
    pub speedup: f64,
    /// Our poses against COLMAP's (reference: COLMAP's model).
    pub ours_vs_colmap: PoseComparison,
    /// Against the ground truth, when one was given: (ours, COLMAP's).
    pub ours_vs_ground_truth: Option<PoseComparison>,
    pub colmap_vs_ground_truth: Option<PoseComparison>,
    pub colmap_models: usize,
}

fn poses(model: &SparseModel) -> Vec<(String, nalgebra::Isometry3<f64>)> {
    model
        .images
        .values()
        .map(|im| (im.name.clone(), im.cam_from_world))
        .collect()
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> CompareError + '_ {
    move |source| CompareError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn last_line(text: &str) -> String {
    text.lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("")
        .to_string()
}

/// Runs COLMAP on a copy of the database; returns its largest model and the number of models.
fn run_colmap(
    database: &Path,
    images: &Path,
    work: &Path,
    options: &CompareOptions,
) -> Result<(SparseModel, usize, f64), CompareError> {
    let copy = work.join("database.db");
    std::fs::copy(database, &copy).map_err(io_error(&copy))?;
    let sparse = work.join("colmap");
    std::fs::create_dir_all(&sparse).map_err(io_error(&sparse))?;
    let started = Instant::now();
    let output = Command::new(&options.colmap)
        .arg("mapper")
        .arg("--database_path")
        .arg(&copy)
        .arg("--image_path")
        .arg(images)
        .arg("--output_path")
        .arg(&sparse)
        .args(&options.mapper_args)
        .env("QT_QPA_PLATFORM", "offscreen")
        .output()
        .map_err(|source| CompareError::Spawn {
            program: options.colmap.clone(),
            source,
        })?;
    let seconds = started.elapsed().as_secs_f64();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    if !output.status.success() {
        return Err(CompareError::ColmapFailed {
            status: output.status.to_string(),
            log: last_line(&log),
        });
    }
    let mut models = Vec::new();
    for entry in std::fs::read_dir(&sparse).map_err(io_error(&sparse))? {
        let entry = entry.map_err(io_error(&sparse))?;
        if entry.path().is_dir() {
            models.push(read_model(entry.path())?);
        }
    }
    let count = models.len();
    let best = models
        .into_iter()
        .max_by_key(|m| (m.images.len(), m.points.len()))
        .ok_or(CompareError::NoColmapModel {
            dir: sparse,
            log: last_line(&log),
        })?;
    Ok((best, count, seconds))
}

/// Maps `database` with ours and with `colmap mapper`, and compares (see the module doc).
pub fn compare_with_colmap(
    database: &Path,
    images: &Path,
    ground_truth: Option<&Path>,
    options: &CompareOptions,
) -> Result<ColmapComparison, CompareError> {
    let (work, remove_work) = match &options.work_dir {
        Some(dir) => (dir.clone(), false),
        None => (
            std::env::temp_dir().join(format!("glomesh-compare-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&work).map_err(io_error(&work))?;
    let result = (|| {
        let db = ColmapDatabase::open(database)?;
        let input_images = db.images()?.len();
        let started = Instant::now();
        let ours = run_global_sfm(&db, &options.sfm, Progress::Stderr)?;
        let ours_seconds = started.elapsed().as_secs_f64();
        drop(db);
        let (colmap, colmap_models, colmap_seconds) = run_colmap(database, images, &work, options)?;

        let ours_vs_colmap =
            compare_poses(&poses(&colmap), &poses(&ours.model), &options.pose_metrics).map_err(
                |source| CompareError::Alignment {
                    what: "ours vs COLMAP",
                    source,
                },
            )?;
        let (ours_vs_ground_truth, colmap_vs_ground_truth) = match ground_truth {
            None => (None, None),
            Some(path) => {
                let reference = poses(&read_model(path)?);
                let against = |model: &SparseModel, what| {
                    compare_poses(&reference, &poses(model), &options.pose_metrics)
                        .map_err(|source| CompareError::Alignment { what, source })
                };
                (
                    Some(against(&ours.model, "ours vs ground truth")?),
                    Some(against(&colmap, "COLMAP vs ground truth")?),
                )
            }
        };
        Ok(ColmapComparison {
            database: database.display().to_string(),
            input_images,
            ours: MapperRow {
                stats: ours.model.stats(),
                wall_seconds: ours_seconds,
            },
            colmap: MapperRow {
                stats: colmap.stats(),
                wall_seconds: colmap_seconds,
            },
            speedup: colmap_seconds / ours_seconds.max(f64::MIN_POSITIVE),
            ours_vs_colmap,
            ours_vs_ground_truth,
            colmap_vs_ground_truth,
            colmap_models,
        })
    })();
    if remove_work {
        let _ = std::fs::remove_dir_all(&work);
    }
    result
}

impl std::fmt::Display for ColmapComparison {
    /// One table: a row per quantity, a column per mapper.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (o, c) = (&self.ours.stats, &self.colmap.stats);
        writeln!(
            f,
            "database: {} ({} images)",
            self.database, self.input_images
        )?;
        writeln!(
            f,
            "{:<28} {:>14} {:>14}",
            "", "glomesh sfm", "colmap mapper"
        )?;
        let rows: [(&str, String, String); 6] = [
            (
                "registered images",
                o.registered_images.to_string(),
                c.registered_images.to_string(),
            ),
            ("points", o.points.to_string(), c.points.to_string()),
            (
                "observations",
                o.observations.to_string(),
                c.observations.to_string(),
            ),
            (
                "mean track length",
                format!("{:.3}", o.mean_track_length),
                format!("{:.3}", c.mean_track_length),
            ),
            (
                "mean reprojection error px",
                format!("{:.3}", o.mean_reprojection_error_px),
                format!("{:.3}", c.mean_reprojection_error_px),
            ),
            (
                "wall time s",
                format!("{:.2}", self.ours.wall_seconds),
                format!("{:.2}", self.colmap.wall_seconds),
            ),
        ];
        for (name, ours, colmap) in rows {
            writeln!(f, "{name:<28} {ours:>14} {colmap:>14}")?;
        }
        writeln!(f, "speed ratio (colmap / ours)  {:.2}x", self.speedup)?;
        let mut pose_line = |what: &str, p: &PoseComparison| {
            writeln!(
                f,
                "{what}: {} common images, rotation error mean {:.3}° median {:.3}° max {:.3}°, \
                 centre error mean {:.4} median {:.4} max {:.4} (reference units), ATE {:.4}",
                p.matched_images,
                p.rotation_error_deg.mean,
                p.rotation_error_deg.median,
                p.rotation_error_deg.max,
                p.centre_error.mean,
                p.centre_error.median,
                p.centre_error.max,
                p.ate
            )
        };
        pose_line("ours vs colmap", &self.ours_vs_colmap)?;
        if let Some(p) = &self.ours_vs_ground_truth {
            pose_line("ours vs ground truth", p)?;
        }
        if let Some(p) = &self.colmap_vs_ground_truth {
            pose_line("colmap vs ground truth", p)?;
        }
        Ok(())
    }
}
