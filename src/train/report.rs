//! [`TrainReport`]: what a training run measured (`metrics.json`), and how it reads.

use std::fmt;

use serde::Serialize;

use super::pre_bundle::PreBundleReport;
use super::trainer::{HeldOutMetrics, PhaseTimes};
use crate::eval::pose::PoseComparison;

/// What a run reports (`metrics.json`).
#[derive(Clone, Debug, Serialize)]
pub struct TrainReport {
    pub steps: u32,
    pub resumed_from_step: Option<u32>,
    pub wall_seconds: f64,
    pub steps_per_second: f64,
    pub phases: PhaseTimes,
    pub num_gaussians: usize,
    pub num_train_views: usize,
    pub held_out: HeldOutMetrics,
    /// Mean held-out PSNR and SSIM every `eval_every` steps (and at the end).
    pub held_out_curve: Vec<HeldOutPoint>,
    /// Wall time of the evaluations inside the loop (not in `wall_seconds`).
    pub evaluation_seconds: f64,
    pub final_loss: Option<f32>,
    pub poses_vs_ground_truth: Option<PoseComparison>,
    /// The poses training started from (after [`Self::pre_bundle`]) against the ground truth.
    pub poses_vs_ground_truth_at_start: Option<PoseComparison>,
    /// The bundle adjustment before training ([`bundle_adjust_model`]; joint runs only).
    pub pre_bundle: Option<PreBundleReport>,
    /// Peak resident memory of the process (lavapipe's buffers live there too), MiB.
    pub peak_rss_mib: f64,
    /// Peak resident memory before the trainer is built (GPU context, model, loaded images), MiB.
    pub peak_rss_before_training_mib: f64,
    /// `(peak_rss_mib − peak_rss_before_training_mib)` per million Gaussians at the end: the
    /// memory that grows with the count (Gaussian buffers, optimizer state, tile lists).
    pub peak_rss_mib_per_million_gaussians: f64,
    pub adapter: String,
    /// What the terms with a report measured (the mesh phase: counts, losses, timings).
    pub terms: std::collections::BTreeMap<String, serde_json::Value>,
}

/// One point of the held-out curve.
#[derive(Clone, Debug, Serialize)]
pub struct HeldOutPoint {
    pub step: u32,
    /// Training wall time up to this step, seconds (evaluations excluded).
    pub wall_seconds: f64,
    pub mean_psnr: f64,
    pub mean_ssim: f64,
}

impl fmt::Display for TrainReport {
    /// The summary lines; with phase syncs (`--bench`) also the table of time per phase and
    /// per term.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "steps {}  wall {:.1} s  {:.2} steps/s  Gaussians {}  held-out PSNR {:.2} dB SSIM \
             {:.4} ({} views)",
            self.steps,
            self.wall_seconds,
            self.steps_per_second,
            self.num_gaussians,
            self.held_out.mean_psnr,
            self.held_out.mean_ssim,
            self.held_out.views.len()
        )?;
        if let Some(pre) = &self.pre_bundle {
            writeln!(
                f,
                "bundle adjustment before training: {} rounds, {} observations dropped, {} \
                 points removed, {:.1} s",
                pre.rounds.len(),
                pre.rounds.iter().map(|r| r.dropped).sum::<usize>(),
                pre.points_removed,
                pre.seconds
            )?;
        }
        for (label, poses) in [
            (
                "poses vs GT at the start",
                &self.poses_vs_ground_truth_at_start,
            ),
            ("poses vs GT", &self.poses_vs_ground_truth),
        ] {
            if let Some(p) = poses {
                writeln!(
                    f,
                    "{label}: rotation error mean {:.3}° max {:.3}°, ATE {:.5}",
                    p.rotation_error_deg.mean, p.rotation_error_deg.max, p.ate
                )?;
            }
        }
        // A per-million slope from a few thousand Gaussians is mostly the fixed cost of tile
        // lists and images, so the line shows it only where it means something.
        let per_million = if self.num_gaussians >= 100_000 {
            format!(
                ", {:.0} MiB per million Gaussians above that",
                self.peak_rss_mib_per_million_gaussians
            )
        } else {
            String::new()
        };
        write!(
            f,
            "peak RSS {:.0} MiB ({:.0} MiB before training{per_million})",
            self.peak_rss_mib, self.peak_rss_before_training_mib
        )?;
        for (name, report) in &self.terms {
            write!(f, "\nterm {name}: {}", compact(report))?;
        }
        if self.phases.backward.is_some() {
            write!(f, "\n{}", PhaseTable(self))?;
        }
        Ok(())
    }
}

/// `key value, …` of a term's report, numbers to 4 significant digits.
fn compact(report: &serde_json::Value) -> String {
    let Some(map) = report.as_object() else {
        return report.to_string();
    };
    map.iter()
        .filter(|(k, _)| !k.starts_with("seconds_"))
        .map(|(k, v)| match v.as_f64() {
            Some(x) if v.is_f64() => format!("{k} {x:.4}"),
            _ => format!("{k} {v}"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The `--bench` table: seconds and share of the wall time per phase, the terms indented
/// under the phase they belong to.
struct PhaseTable<'a>(&'a TrainReport);

impl fmt::Display for PhaseTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (r, p) = (self.0, &self.0.phases);
        let total = r.wall_seconds.max(1e-9);
        let term = |name: &str| p.terms.iter().find(|t| t.name == name).map(|t| t.seconds);
        let mut rows: Vec<(String, f64)> = vec![
            ("render forward".into(), p.render_forward),
            ("GPU terms + backward + Adam".into(), p.loss_backward_adam),
        ];
        let host = ["joint_ba"];
        for t in p.terms.iter().filter(|t| !host.contains(&t.name.as_str())) {
            rows.push((format!("  term {}", t.name), t.seconds));
            // A term's own split (the mesh phase: readback, Delaunay, marching tets, …).
            let report = r.terms.get(&t.name).and_then(|v| v.as_object());
            for (key, value) in report.into_iter().flatten() {
                if let (Some(part), Some(s)) = (key.strip_prefix("seconds_"), value.as_f64()) {
                    rows.push((format!("    {}", part.replace('_', " ")), s));
                }
            }
        }
        rows.push(("  render backward".into(), p.backward.unwrap_or(0.0)));
        rows.push(("  Adam + noise + readbacks".into(), p.adam.unwrap_or(0.0)));
        rows.push((
            "host terms + pose/point updates (CPU)".into(),
            p.bundle_adjustment,
        ));
        if let Some(s) = term("joint_ba") {
            rows.push(("  term joint_ba".into(), s));
        }
        rows.push(("densification".into(), p.densification));
        rows.push(("checkpoints".into(), p.checkpoints));
        writeln!(f, "| phase | seconds | share |")?;
        write!(f, "|---|---:|---:|")?;
        for (name, s) in rows {
            write!(f, "\n| {name} | {s:.2} | {:.0}% |", 100.0 * s / total)?;
        }
        Ok(())
    }
}

/// Peak resident set size of this process in MiB (`VmHWM`), 0 where /proc is missing.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).map(str::to_string))
        })
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}
