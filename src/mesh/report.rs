//! The document `glomesh quality` prints: the quality report of a mesh file, the problems it
//! shows, and optionally the CGAL cross-check and the tet quality of a tet mesh; as text or JSON
//! (the HTML page is [`super::report_html`]).

use std::fmt::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::quality::{tet_quality, QualityOptions, QualityReport, TetQuality};
use super::quality_cgal::CgalCrossCheck;
use super::tet_file::TetMesh;
use super::MeshError;

/// Tet quality of a tet mesh file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TetFileQuality {
    pub path: String,
    pub vertex_count: usize,
    pub quality: TetQuality,
}

impl TetFileQuality {
    /// Mean-ratio statistics of `mesh` (read from `path`) in `bins` histogram bins.
    pub fn new(path: &Path, mesh: &TetMesh, bins: usize) -> Self {
        Self {
            path: path.display().to_string(),
            vertex_count: mesh.positions.len(),
            quality: tet_quality(&mesh.positions, &mesh.tets, bins),
        }
    }
}

/// Everything `glomesh quality` reports about one mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityDocument {
    /// The mesh file.
    pub mesh: String,
    pub report: QualityReport,
    /// Facts that make the mesh unfit as a closed 2-manifold surface, in words (empty: none).
    pub problems: Vec<String>,
    pub cgal: Option<CgalCrossCheck>,
    pub tets: Option<TetFileQuality>,
}

/// Checks the thresholds a user gave: needle ratio finite and ≥ 1, cap angle in [90°, 180°]
/// (the range CGAL's cap predicate takes, and the only one where "largest angle ≥ θ" singles
/// out flat triangles).
pub fn check_options(options: &QualityOptions) -> Result<(), MeshError> {
    if !(options.needle_ratio.is_finite() && options.needle_ratio >= 1.0) {
        return Err(MeshError::Input(format!(
            "needle ratio {} must be a finite ratio >= 1",
            options.needle_ratio
        )));
    }
    if !(90.0..=180.0).contains(&options.cap_angle_deg) {
        return Err(MeshError::Input(format!(
            "cap angle {}° must lie in [90, 180] degrees",
            options.cap_angle_deg
        )));
    }
    Ok(())
}

/// The problems of `report`, one sentence each.
pub fn problems(report: &QualityReport) -> Vec<String> {
    let mut out = Vec::new();
    if report.non_manifold_edges > 0 {
        out.push(format!(
            "non-manifold: {} edges with three or more faces",
            report.non_manifold_edges
        ));
    }
    if report.boundary_edges > 0 {
        out.push(format!(
            "open: {} boundary edges (one face)",
            report.boundary_edges
        ));
    }
    if report.faces_out_of_range > 0 {
        out.push(format!(
            "{} faces index past the {} vertices",
            report.faces_out_of_range, report.vertex_count
        ));
    }
    if report.faces_non_finite > 0 {
        out.push(format!(
            "{} faces have a non-finite vertex",
            report.faces_non_finite
        ));
    }
    if let Some(si) = report.self_intersections.as_ref().filter(|s| s.pairs > 0) {
        out.push(format!(
            "self-intersecting: {} pairs of faces ({} faces), first {:?}",
            si.pairs, si.faces, si.first_pairs
        ));
    }
    let d = &report.degenerate;
    if d.collinear + d.needle + d.cap > 0 {
        out.push(format!(
            "degenerate: {} faces ({:.4}%)",
            d.collinear + d.needle + d.cap,
            100.0 * d.fraction
        ));
    }
    out
}

impl QualityDocument {
    /// A document for `report` of `mesh_path`, with its problems filled in.
    pub fn new(mesh_path: &Path, report: QualityReport) -> Self {
        Self {
            mesh: mesh_path.display().to_string(),
            problems: problems(&report),
            report,
            cgal: None,
            tets: None,
        }
    }

    /// Rows of the summary table as (label, value), shared by the text and HTML outputs.
    pub fn rows(&self) -> Vec<(String, String)> {
        let r = &self.report;
        let d = &r.degenerate;
        let g = &r.gradation;
        let mut rows = vec![
            ("vertices".into(), r.vertex_count.to_string()),
            ("faces".into(), r.face_count.to_string()),
        ];
        if let Some(fpg) = r.faces_per_gaussian {
            rows.push(("faces per Gaussian".into(), format!("{fpg:.4}")));
        }
        rows.extend([
            ("components".into(), r.components.to_string()),
            ("boundary edges".into(), r.boundary_edges.to_string()),
            (
                "non-manifold edges".into(),
                r.non_manifold_edges.to_string(),
            ),
            (
                "self-intersecting face pairs (faces)".into(),
                r.self_intersections
                    .as_ref()
                    .map_or("not computed".into(), |s| {
                        format!("{} ({})", s.pairs, s.faces)
                    }),
            ),
            (
                "faces out of range / non-finite".into(),
                format!("{} / {}", r.faces_out_of_range, r.faces_non_finite),
            ),
            (
                "S3 mean / min".into(),
                format!("{:.4} / {:.4}", r.s3.mean, r.s3.min),
            ),
            (
                "collinear faces (zero area, exact)".into(),
                d.collinear.to_string(),
            ),
            (
                format!("needle faces (longest/shortest edge >= {})", d.needle_ratio),
                d.needle.to_string(),
            ),
            (
                format!("cap faces (largest angle >= {} deg)", d.cap_angle_deg),
                d.cap.to_string(),
            ),
            (
                "degenerate fraction".into(),
                format!("{:.6} ({:.4}%)", d.fraction, 100.0 * d.fraction),
            ),
            (
                "gradation mean / p99 / max".into(),
                format!("{:.4} / {:.4} / {:.4}", g.mean, g.p99, g.max),
            ),
            (
                "gradation pairs (with a zero-area face)".into(),
                format!("{} ({})", g.pairs, g.pairs_with_zero_area),
            ),
        ]);
        rows
    }

    /// The readable text form.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "mesh  {}", self.mesh);
        let rows = self.rows();
        let w = rows.iter().map(|(l, _)| l.len()).max().unwrap_or(0);
        for (l, v) in &rows {
            let _ = writeln!(s, "  {l:<w$}  {v}");
        }
        let d = &self.report.degenerate;
        let _ = writeln!(
            s,
            "  classes are exclusive (collinear, then needle, then cap); collinear test: {}",
            d.collinear_test
        );
        let _ = writeln!(s, "S3 histogram (mean ratio, 1 = equilateral)");
        write_histogram(&mut s, &self.report.s3.histogram);
        if self.problems.is_empty() {
            let _ = writeln!(
                s,
                "problems  none (closed, manifold, no degenerate faces, no self-intersections)"
            );
        } else {
            let _ = writeln!(s, "problems");
            for p in &self.problems {
                let _ = writeln!(s, "  - {p}");
            }
        }
        if let Some(c) = &self.cgal {
            let _ = writeln!(
                s,
                "CGAL {} cross-check, {} faces, independent flags, needle ratio {}, cap angle {} deg (cos {:.17})",
                c.cgal_version, c.faces, c.needle_ratio, c.cap_angle_deg, c.cap_cos
            );
            let w = c.classes.iter().map(|a| a.class.len()).max().unwrap_or(0);
            let _ = writeln!(
                s,
                "  {:<w$}  {:>9}  {:>9}  {:>12}  first faces",
                "class", "ours", "CGAL", "disagreeing"
            );
            for a in &c.classes {
                let _ = writeln!(
                    s,
                    "  {:<w$}  {:>9}  {:>9}  {:>12}  {:?}",
                    a.class, a.ours, a.cgal, a.disagreements, a.first_faces
                );
            }
            let _ = writeln!(
                s,
                "  faces decided by the exact fallback (borderline in f64): {}",
                c.exact_fallbacks
            );
        }
        if let Some(t) = &self.tets {
            let q = &t.quality;
            let _ = writeln!(
                s,
                "tets  {}: {} vertices, {} tets ({} skipped), mean ratio mean {:.4}, min {:.4}",
                t.path, t.vertex_count, q.tet_count, q.tets_skipped, q.mean, q.min
            );
            write_histogram(&mut s, &q.histogram);
        }
        s
    }
}

/// Text bars, one line per bin of [0, 1], scaled to the largest bin.
fn write_histogram(s: &mut String, histogram: &[u64]) {
    const WIDTH: f64 = 40.0;
    let max = histogram.iter().copied().max().unwrap_or(0).max(1) as f64;
    let n = histogram.len().max(1) as f64;
    for (b, &c) in histogram.iter().enumerate() {
        let bar = ((c as f64 / max) * WIDTH).round() as usize;
        let bar = if c > 0 { bar.max(1) } else { 0 };
        let _ = writeln!(
            s,
            "  [{:.2}, {:.2}{}  {:<40}  {}",
            b as f64 / n,
            (b + 1) as f64 / n,
            if b + 1 == histogram.len() { "]" } else { ")" },
            "#".repeat(bar),
            c
        );
    }
}
