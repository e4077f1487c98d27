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
    /// Centres against the images' GPS priors (`prior_t*` as latitude, longitude, altitude, in
    /// local metres), when every image has one: (ours, COLMAP's). Rotation errors are
    /// meaningless here (GPS has no orientation); read the centre errors (metres) and ATE.
    pub ours_vs_gps: Option<PoseComparison>,
    pub colmap_vs_gps: Option<PoseComparison>,
    pub colmap_models: usize,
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
        let db_images: Vec<_> = db.images()?.into_values().collect();
        let input_images = db_images.len();
        let gps = gps_centres(&db_images).filter(|g| g.len() >= 3);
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
        let (ours_vs_gps, colmap_vs_gps) = match &gps {
            None => (None, None),
            Some(reference) => (
                compare_poses(reference, &poses(&ours.model), &options.pose_metrics).ok(),
                compare_poses(reference, &poses(&colmap), &options.pose_metrics).ok(),
            ),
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
            ours_vs_gps,
            colmap_vs_gps,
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
