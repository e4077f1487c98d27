//! Our global mapper against COLMAP 3.8's incremental `mapper` on the same database, timed in the
//! same run: model statistics, wall times, and pose agreement (Sim(3)-aligned, SPEC §7) with
//! each other and optionally with a ground truth (a COLMAP model or a NeRF `transforms*.json`).
//! COLMAP failing (non-zero exit, or no model: "No good initial image pair found" on hard scenes)
//! is a result, not an error: ours is still reported, and COLMAP's column says why it failed.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde::Serialize;

use crate::eval::{compare_poses, PoseComparison, PoseMetricsOptions};
use crate::io::colmap_db::{ColmapDatabase, DbError};
use crate::io::colmap_model::{read_model, ModelError, ModelStats, SparseModel};
use crate::io::ground_truth::read_ground_truth;
use crate::io::nerf_transforms::NerfError;

use super::mapper::{run_global_sfm, Progress, SfmError, SfmOptions, SfmResult};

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
    /// Our mapper gave no model; COLMAP's mapper was still run on the same database, so that the
    /// one line says what each did.
    #[error("{ours} (COLMAP's mapper on the same database: {colmap})")]
    OursFailed { ours: Box<SfmError>, colmap: String },
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    NerfTransforms(#[from] NerfError),
    #[error(transparent)]
    GroundTruth(#[from] crate::io::ground_truth::GroundTruthError),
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
}

/// One mapper's row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct MapperRow {
    pub stats: ModelStats,
    pub wall_seconds: f64,
}

/// Why `colmap mapper` gave no model, and how long it took to give up.
#[derive(Clone, Debug, Serialize)]
pub struct ColmapFailure {
    /// The exit status when non-zero, then COLMAP's last log line.
    pub reason: String,
    pub wall_seconds: f64,
}

/// What [`compare_with_colmap`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct ColmapComparison {
    pub database: String,
    pub input_images: usize,
    pub ours: MapperRow,
    /// COLMAP's largest model; `None` when it failed (then `colmap_failure` says why).
    pub colmap: Option<MapperRow>,
    pub colmap_failure: Option<ColmapFailure>,
    /// COLMAP's wall time over ours (also when it failed: the time it took to give up).
    pub speedup: f64,
    /// Our poses against COLMAP's (reference: COLMAP's model), when COLMAP made one.
    pub ours_vs_colmap: Option<PoseComparison>,
    /// Against the ground truth, when one was given: (ours, COLMAP's).
    pub ours_vs_ground_truth: Option<PoseComparison>,
    pub colmap_vs_ground_truth: Option<PoseComparison>,
    /// Ours against the ground truth on the images COLMAP registered only, when it registered
    /// fewer than we did: the like-for-like figure beside `colmap_vs_ground_truth` (extra
    /// images come from weaker pairs).
    pub ours_vs_ground_truth_on_colmaps_images: Option<PoseComparison>,
    /// Centres against the images' GPS priors (`prior_t*` as latitude, longitude, altitude, in
    /// local metres), when every image has one: (ours, COLMAP's). Rotation errors are
    /// meaningless here (GPS has no orientation); read the centre errors (metres) and ATE.
    pub ours_vs_gps: Option<PoseComparison>,
    pub colmap_vs_gps: Option<PoseComparison>,
    pub colmap_models: usize,
    /// Comparisons that could not be aligned (e.g. fewer than 3 common images), with why.
    pub alignment_failures: Vec<String>,
}

/// Mean Earth radius in metres (WGS-84 mean radius), for the local equirectangular projection.
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// GPS priors as camera centres in local metres (east, north, up) about the first image, with an
/// identity rotation; `None` unless every image has a plausible (lat, lon, alt) prior. The
/// equirectangular projection is exact to well under a centimetre over a few hundred metres.
pub fn gps_centres(
    images: &[crate::io::colmap_db::DbImage],
) -> Option<Vec<(String, nalgebra::Isometry3<f64>)>> {
    let mut lla = Vec::with_capacity(images.len());
    for image in images {
        let [Some(lat), Some(lon), Some(alt)] = image.prior_t else {
            return None;
        };
        if !(lat.abs() <= 90.0 && lon.abs() <= 180.0 && alt.is_finite()) {
            return None;
        }
        lla.push((image.name.clone(), lat, lon, alt));
    }
    let (_, lat0, lon0, alt0) = lla.first()?.clone();
    Some(
        lla.into_iter()
            .map(|(name, lat, lon, alt)| {
                let east = (lon - lon0).to_radians() * lat0.to_radians().cos() * EARTH_RADIUS_M;
                let north = (lat - lat0).to_radians() * EARTH_RADIUS_M;
                let centre = nalgebra::Point3::new(east, north, alt - alt0);
                (
                    name,
                    crate::geometry::pose_from_rotation_centre(
                        nalgebra::UnitQuaternion::identity(),
                        &centre,
                    ),
                )
            })
            .collect(),
    )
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

/// Why COLMAP stopped: its last log line, after its last "=> …" verdict line when there is one
/// (3.8 ends a failed run with "ERROR: failed to create sparse model" after the line that says
/// why, "=> No good initial image pair found.").
fn failure_reason(log: &str) -> String {
    let last = last_line(log);
    let verdict = log
        .lines()
        .rev()
        .map(str::trim)
        .find_map(|l| l.strip_prefix("=>"))
        .map(str::trim);
    match verdict {
        Some(v) if !v.is_empty() && v != last => format!("{v} ({last})"),
        _ => last,
    }
}

/// What one `colmap mapper` run gave: its largest model and the number of models, or why none.
enum ColmapRun {
    Mapped {
        model: SparseModel,
        models: usize,
        seconds: f64,
    },
    Failed(ColmapFailure),
}

/// Runs COLMAP on a copy of the database. Only a COLMAP that cannot be started (or a model we
/// cannot read) is an error; a mapper that finds nothing is a [`ColmapRun::Failed`].
fn run_colmap(
    database: &Path,
    images: &Path,
    work: &Path,
    options: &CompareOptions,
) -> Result<ColmapRun, CompareError> {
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
        return Ok(ColmapRun::Failed(ColmapFailure {
            reason: format!("{}: {}", output.status, failure_reason(&log)),
            wall_seconds: seconds,
        }));
    }
    let mut models = Vec::new();
    for entry in std::fs::read_dir(&sparse).map_err(io_error(&sparse))? {
        let entry = entry.map_err(io_error(&sparse))?;
        if entry.path().is_dir() {
            models.push(read_model(entry.path())?);
        }
    }
    let count = models.len();
    Ok(
        match models
            .into_iter()
            .max_by_key(|m| (m.images.len(), m.points.len()))
        {
            Some(model) => ColmapRun::Mapped {
                model,
                models: count,
                seconds,
            },
            None => ColmapRun::Failed(ColmapFailure {
                reason: format!("no model written: {}", failure_reason(&log)),
                wall_seconds: seconds,
            }),
        },
    )
}

/// Maps `database` with ours and with `colmap mapper`, and compares (see the module doc).
pub fn compare_with_colmap(
    database: &Path,
    images: &Path,
    ground_truth: Option<&Path>,
    options: &CompareOptions,
) -> Result<ColmapComparison, CompareError> {
    compare_with_colmap_keeping_ours(database, images, ground_truth, options).map(|(c, _)| c)
}

/// [`compare_with_colmap`], also returning our mapper's result (`glomesh reconstruct
/// --compare-colmap` writes it as its SfM stage's model).
pub fn compare_with_colmap_keeping_ours(
    database: &Path,
    images: &Path,
    ground_truth: Option<&Path>,
    options: &CompareOptions,
) -> Result<(ColmapComparison, SfmResult), CompareError> {
    let (work, remove_work) = match &options.work_dir {
        Some(dir) => (dir.clone(), false),
        None => (
            std::env::temp_dir().join(format!("glomesh-compare-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&work).map_err(io_error(&work))?;
    let result = (|| {
        // Read before either mapper runs, so a bad ground truth fails fast.
        let reference = ground_truth.map(read_ground_truth).transpose()?;
        if !images.is_dir() {
            return Err(CompareError::Io {
                path: images.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "no such directory (the --images directory)",
                ),
            });
        }
        let db = ColmapDatabase::open(database)?;
        let db_images: Vec<_> = db.images()?.into_values().collect();
        let input_images = db_images.len();
        let gps = gps_centres(&db_images).filter(|g| g.len() >= 3);
        let started = Instant::now();
        let ours = match run_global_sfm(&db, &options.sfm, Progress::Stderr) {
            Ok(ours) => ours,
            // A database our reader refuses is bad input, not a mapping result to compare:
            // COLMAP would map (or abort on) the same damage.
            Err(input @ SfmError::Input(_)) => return Err(input.into()),
            Err(ours) => {
                drop(db);
                let colmap = match run_colmap(database, images, &work, options)? {
                    ColmapRun::Mapped { model, seconds, .. } => format!(
                        "{} images, {} points in {seconds:.2} s",
                        model.images.len(),
                        model.points.len()
                    ),
                    ColmapRun::Failed(failure) => {
                        format!(
                            "failed — {} ({:.2} s)",
                            failure.reason, failure.wall_seconds
                        )
                    }
                };
                return Err(CompareError::OursFailed {
                    ours: Box::new(ours),
                    colmap,
                });
            }
        };
        let ours_seconds = started.elapsed().as_secs_f64();
        drop(db);
        let (colmap, colmap_failure, colmap_models, colmap_seconds) =
            match run_colmap(database, images, &work, options)? {
                ColmapRun::Mapped {
                    model,
                    models,
                    seconds,
                } => (Some(model), None, models, seconds),
                ColmapRun::Failed(failure) => {
                    let seconds = failure.wall_seconds;
                    (None, Some(failure), 0, seconds)
                }
            };

        // A model too small to align (fewer than 3 common images) is a finding, not an error:
        // the table says so and the other comparisons still run.
        let mut alignment_failures = Vec::new();
        let mut align =
            |reference: &[(String, nalgebra::Isometry3<f64>)], model: &SparseModel, what: &str| {
                match compare_poses(reference, &model.named_poses(), &options.pose_metrics) {
                    Ok(p) => Some(p),
                    Err(e) => {
                        alignment_failures.push(format!("{what}: {e}"));
                        None
                    }
                }
            };
        let ours_vs_colmap = colmap
            .as_ref()
            .and_then(|c| align(&c.named_poses(), &ours.model, "ours vs colmap"));
        let (ours_vs_ground_truth, colmap_vs_ground_truth) = match &reference {
            None => (None, None),
            Some(reference) => (
                align(reference, &ours.model, "ours vs ground truth"),
                colmap
                    .as_ref()
                    .and_then(|c| align(reference, c, "colmap vs ground truth")),
            ),
        };
        let ours_vs_ground_truth_on_colmaps_images = match (&reference, &colmap) {
            (Some(reference), Some(c)) if c.images.len() < ours.model.images.len() => {
                let names: std::collections::BTreeSet<&str> =
                    c.images.values().map(|i| i.name.as_str()).collect();
                let subset: Vec<_> = reference
                    .iter()
                    .filter(|(name, _)| names.contains(name.as_str()))
                    .cloned()
                    .collect();
                align(
                    &subset,
                    &ours.model,
                    "ours vs ground truth on COLMAP's images",
                )
            }
            _ => None,
        };
        let (ours_vs_gps, colmap_vs_gps) = match &gps {
            None => (None, None),
            Some(reference) => (
                compare_poses(reference, &ours.model.named_poses(), &options.pose_metrics).ok(),
                colmap.as_ref().and_then(|c| {
                    compare_poses(reference, &c.named_poses(), &options.pose_metrics).ok()
                }),
            ),
        };
        let comparison = ColmapComparison {
            database: database.display().to_string(),
            input_images,
            ours: MapperRow {
                stats: ours.model.stats(),
                wall_seconds: ours_seconds,
            },
            colmap: colmap.as_ref().map(|c| MapperRow {
                stats: c.stats(),
                wall_seconds: colmap_seconds,
            }),
            colmap_failure,
            speedup: colmap_seconds / ours_seconds.max(f64::MIN_POSITIVE),
            ours_vs_colmap,
            ours_vs_ground_truth,
            colmap_vs_ground_truth,
            ours_vs_ground_truth_on_colmaps_images,
            ours_vs_gps,
            colmap_vs_gps,
            colmap_models,
            alignment_failures,
        };
        Ok((comparison, ours))
    })();
    if remove_work {
        let _ = std::fs::remove_dir_all(&work);
    }
    result
}

impl std::fmt::Display for ColmapComparison {
    /// One table: a row per quantity, a column per mapper.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let o = &self.ours.stats;
        // COLMAP's column: its values, or "failed — why" in the first row and "—" below.
        let c = self.colmap.as_ref().map(|c| &c.stats);
        let colmap_cell = |value: &dyn Fn(&ModelStats) -> String, first: bool| match c {
            Some(c) => value(c),
            None if first => match &self.colmap_failure {
                Some(failure) => format!("failed — {}", failure.reason),
                None => "failed".to_string(),
            },
            None => "—".to_string(),
        };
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
                colmap_cell(&|c| c.registered_images.to_string(), true),
            ),
            (
                "points",
                o.points.to_string(),
                colmap_cell(&|c| c.points.to_string(), false),
            ),
            (
                "observations",
                o.observations.to_string(),
                colmap_cell(&|c| c.observations.to_string(), false),
            ),
            (
                "mean track length",
                format!("{:.3}", o.mean_track_length),
                colmap_cell(&|c| format!("{:.3}", c.mean_track_length), false),
            ),
            (
                "mean reprojection error px",
                format!("{:.3}", o.mean_reprojection_error_px),
                colmap_cell(&|c| format!("{:.3}", c.mean_reprojection_error_px), false),
            ),
            (
                "wall time s",
                format!("{:.2}", self.ours.wall_seconds),
                format!(
                    "{:.2}",
                    self.colmap
                        .as_ref()
                        .map(|c| c.wall_seconds)
                        .or(self.colmap_failure.as_ref().map(|f| f.wall_seconds))
                        .unwrap_or(f64::NAN)
                ),
            ),
        ];
        for (name, ours, colmap) in rows {
            writeln!(f, "{name:<28} {ours:>14} {colmap:>14}")?;
        }
        writeln!(f, "speed ratio (colmap / ours)  {:.2}x", self.speedup)?;
        let mut pose_line = |what: &str, p: &PoseComparison| {
            writeln!(
                f,
                "{what}: {} common images of {} in the reference, rotation error mean {:.3}° \
                 median {:.3}° max {:.3}°, centre error mean {:.4} median {:.4} max {:.4} \
                 (reference units), ATE {:.4}, AUC (images missing from the model count as \
                 failures) {}",
                p.matched_images,
                p.reference_images,
                p.rotation_error_deg.mean,
                p.rotation_error_deg.median,
                p.rotation_error_deg.max,
                p.centre_error.mean,
                p.centre_error.median,
                p.centre_error.max,
                p.ate,
                p.auc
                    .iter()
                    .map(|(t, a)| format!("@{t}° {a:.3}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        };
        if let Some(p) = &self.ours_vs_colmap {
            pose_line("ours vs colmap", p)?;
        }
        if let Some(p) = &self.ours_vs_ground_truth {
            pose_line("ours vs ground truth", p)?;
        }
        if let Some(p) = &self.colmap_vs_ground_truth {
            pose_line("colmap vs ground truth", p)?;
        }
        if let Some(p) = &self.ours_vs_ground_truth_on_colmaps_images {
            pose_line("ours vs ground truth on colmap's images", p)?;
        }
        for failure in &self.alignment_failures {
            writeln!(f, "not aligned: {failure}")?;
        }
        for (what, p) in [("ours", &self.ours_vs_gps), ("colmap", &self.colmap_vs_gps)] {
            if let Some(p) = p {
                writeln!(
                    f,
                    "{what} vs GPS priors: {} images, centre error mean {:.2} m median {:.2} m \
                     max {:.2} m, ATE {:.2} m ({} alignment inliers)",
                    p.matched_images,
                    p.centre_error.mean,
                    p.centre_error.median,
                    p.centre_error.max,
                    p.ate,
                    p.alignment_inliers
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::{CameraId, ImageId};
    use crate::io::colmap_db::DbImage;

    #[test]
    fn the_failure_reason_keeps_colmaps_verdict() {
        let log = "Finding good initial image pair\n  => No good initial image pair found.\n\
                   Elapsed time: 0.011 [minutes]\nERROR: failed to create sparse model\n\n";
        assert_eq!(
            failure_reason(log),
            "No good initial image pair found. (ERROR: failed to create sparse model)"
        );
        assert_eq!(failure_reason("a\nb\n"), "b");
        assert_eq!(failure_reason(""), "");
    }

    #[test]
    fn gps_priors_become_local_metres() {
        let mut a = DbImage::new(ImageId(1), "a.jpg", CameraId(1));
        a.prior_t = [Some(55.0), Some(13.0), Some(30.0)];
        let mut b = a.clone();
        b.name = "b.jpg".into();
        // 0.001° north (111.195 m on the mean sphere), 0.001° east (× cos 55°), 2 m up.
        b.prior_t = [Some(55.001), Some(13.001), Some(32.0)];
        let centres = gps_centres(&[a.clone(), b]).unwrap();
        let c = crate::geometry::centre(&centres[1].1);
        assert!((c.y - 111.195).abs() < 1e-3, "{c}");
        assert!(
            (c.x - 111.195 * 55f64.to_radians().cos()).abs() < 1e-3,
            "{c}"
        );
        assert!((c.z - 2.0).abs() < 1e-12);
        let mut no_prior = a;
        no_prior.prior_t[2] = None;
        assert!(gps_centres(&[no_prior]).is_none());
    }
}
