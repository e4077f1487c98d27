//! What the report reads from a run directory: the training metrics, the stage manifests, the
//! quality document, the photo list. `metrics.json` is read through its own lenient structs
//! (every field defaulted) so a report still renders for runs written by older versions.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::ReportError;
use crate::mesh::report::QualityDocument;

/// The stage folders of a reconstruct run, in order; the same names as
/// `pipeline::Stage::dir_name` (a test checks), kept here because the pipeline calls the report
/// and a room does not import a higher one.
pub const STAGE_DIRS: [&str; 5] = ["01-features", "02-sfm", "03-train", "04-mesh", "05-eval"];
pub const TRAIN_DIR: &str = "03-train";
pub const SFM_MODEL: &str = "02-sfm/0";
pub const MESH_OBJ: &str = "04-mesh/mesh.obj";
pub const QUALITY_JSON: &str = "04-mesh/mesh.obj.quality.json";
/// Written by the SfM stage with `reconstruct --compare-colmap`.
pub const COMPARE_COLMAP_JSON: &str = "02-sfm/compare-colmap.json";

/// The SfM stage's comparison with COLMAP, when the run made one.
pub fn read_colmap_comparison(run: &Path) -> Option<serde_json::Value> {
    let bytes = std::fs::read(run.join(COMPARE_COLMAP_JSON)).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// The parts of `metrics.json` ([`crate::train::report::TrainReport`]) the report shows.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default)]
pub struct TrainMetrics {
    pub steps: u32,
    pub resumed_from_step: Option<u32>,
    pub wall_seconds: f64,
    pub steps_per_second: f64,
    /// Seconds per training phase (nested as `TrainReport::phases` writes it).
    pub phases: serde_json::Value,
    pub num_gaussians: usize,
    pub num_train_views: usize,
    pub held_out: HeldOut,
    pub held_out_curve: Vec<CurvePoint>,
    pub evaluation_seconds: f64,
    pub final_loss: Option<f64>,
    /// Training loss per logged step, where a run records one (not yet written by `train`).
    pub loss_curve: Vec<LossPoint>,
    pub peak_rss_mib: f64,
    pub peak_rss_before_training_mib: f64,
    pub adapter: String,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default)]
pub struct HeldOut {
    pub views: Vec<String>,
    pub psnr: Vec<f64>,
    pub ssim: Vec<f64>,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
}

impl HeldOut {
    /// (PSNR dB, SSIM) of the held-out view `name`, if training evaluated it.
    pub fn of(&self, name: &str) -> Option<(f64, f64)> {
        let i = self.views.iter().position(|v| v == name)?;
        Some((*self.psnr.get(i)?, *self.ssim.get(i)?))
    }
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default)]
pub struct CurvePoint {
    pub step: u32,
    pub wall_seconds: f64,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default)]
pub struct LossPoint {
    pub step: u32,
    pub loss: f64,
}

/// One stage's manifest, where the stage finished.
#[derive(Clone, Debug)]
pub struct StageTime {
    pub stage: String,
    /// Wall seconds of the stage's last run; `None` where it has no readable manifest.
    pub seconds: Option<f64>,
}

/// Reads and parses the JSON file `path`.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReportError> {
    let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| ReportError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

pub fn read_metrics(run: &Path) -> Result<TrainMetrics, ReportError> {
    read_json(&run.join(TRAIN_DIR).join("metrics.json"))
}

pub fn read_quality(run: &Path) -> Result<QualityDocument, ReportError> {
    read_json(&run.join(QUALITY_JSON))
}

/// The `seconds` of every stage's manifest (a stage that has none did not finish).
pub fn stage_times(run: &Path) -> Vec<StageTime> {
    #[derive(Deserialize)]
    struct Seconds {
        seconds: f64,
    }
    STAGE_DIRS
        .iter()
        .map(|dir| StageTime {
            stage: dir.to_string(),
            seconds: read_json::<Seconds>(&run.join(dir).join("manifest.json"))
                .ok()
                .map(|m| m.seconds),
        })
        .collect()
}

/// The photos in `dir` (`.jpg`, `.jpeg`, `.png`, any case), sorted by name.
pub fn list_photos(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut photos: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png")
                })
        })
        .collect();
    photos.sort();
    Ok(photos)
}

/// Checks that `run` holds what the report is made from, naming the first thing missing.
pub fn check_run(run: &Path) -> Result<(), ReportError> {
    for missing in [
        "03-train/metrics.json",
        "03-train/splats.ply",
        "03-train/sparse",
        "03-train/config.toml",
        MESH_OBJ,
        QUALITY_JSON,
    ] {
        if !run.join(missing).exists() {
            return Err(ReportError::NotARun {
                dir: run.to_path_buf(),
                missing,
            });
        }
    }
    Ok(())
}

/// `count` indices spread evenly over `0..n` (all of them when `n ≤ count`), ascending.
pub fn spread(n: usize, count: usize) -> Vec<usize> {
    if n <= count {
        return (0..n).collect();
    }
    if count == 0 {
        return Vec::new();
    }
    // Centres of `count` equal bins, so the first and last items are not both forced in.
    (0..count).map(|k| (2 * k + 1) * n / (2 * count)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_dirs_match_the_pipeline() {
        let names: Vec<&str> = crate::pipeline::Stage::ALL
            .iter()
            .map(|s| s.dir_name())
            .collect();
        assert_eq!(names, STAGE_DIRS);
        assert_eq!(STAGE_DIRS[2], TRAIN_DIR);
        assert!(SFM_MODEL.starts_with(STAGE_DIRS[1]) && MESH_OBJ.starts_with(STAGE_DIRS[3]));
    }

    #[test]
    fn spread_is_even_distinct_and_in_range() {
        assert_eq!(spread(5, 8), vec![0, 1, 2, 3, 4]);
        assert_eq!(spread(100, 4), vec![12, 37, 62, 87]);
        assert_eq!(spread(9, 0), Vec::<usize>::new());
        for (n, c) in [(10, 3), (66, 48), (7, 6)] {
            let s = spread(n, c);
            assert_eq!(s.len(), c);
            assert!(s.windows(2).all(|w| w[0] < w[1]) && *s.last().unwrap() < n);
        }
    }

    #[test]
    fn metrics_parse_leniently_and_find_views() {
        let m: TrainMetrics = serde_json::from_str(
            r#"{"steps": 30, "held_out": {"views": ["a.jpg", "b.jpg"], "psnr": [10.0, 12.5],
                "ssim": [0.2, 0.4]}, "held_out_curve": [{"step": 30, "mean_psnr": 11.25}],
                "unknown_field": 1}"#,
        )
        .expect("parse");
        assert_eq!(m.steps, 30);
        assert_eq!(m.held_out.of("b.jpg"), Some((12.5, 0.4)));
        assert_eq!(m.held_out.of("c.jpg"), None);
        assert_eq!(m.held_out_curve[0].mean_psnr, 11.25);
        assert!(m.loss_curve.is_empty() && m.final_loss.is_none());
    }
}
