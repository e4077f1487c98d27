//! Mesh accuracy against a ground-truth mesh (SPEC §7): uniform area-weighted surface samples on
//! both meshes, point-to-surface distances on `parry3d`'s BVH, accuracy (predicted → GT),
//! completeness (GT → predicted), Chamfer, and precision / recall / F-score at a threshold τ.
//! Distances are reported as fractions of the GT bounding-box diagonal (and in mesh units).

use std::fmt;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::mesh::spatial::SurfaceIndex;
use crate::mesh::{read_mesh, MeshError, TriMesh};

use super::pose::Stats;

/// Options of [`mesh_accuracy`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshAccuracyOptions {
    /// Surface samples drawn on each mesh (count); 100,000 (DTU's and Tanks and Temples'
    /// evaluations sample on the order of 10⁵–10⁶ points; 10⁵ puts the sampling noise of a mean
    /// distance well under 1% of itself).
    pub samples: usize,
    /// The F-score threshold τ as a fraction of the GT bounding-box diagonal; 0.01 (the 1% of
    /// the acceptance line, as MILo reports it).
    pub tau: f64,
    /// Seed of the samples; the predicted mesh draws from stream 0, the GT from stream 1, so the
    /// same mesh on both sides still gets two independent sample sets.
    pub seed: u64,
}

impl Default for MeshAccuracyOptions {
    fn default() -> Self {
        Self {
            samples: 100_000,
            tau: 0.01,
            seed: 0,
        }
    }
}

/// Errors of the mesh accuracy evaluation.
#[derive(Debug, thiserror::Error)]
pub enum MeshAccuracyError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("--samples {0}: must be at least 1")]
    Samples(usize),
    #[error("--tau {0}: must be a finite fraction of the GT bounding-box diagonal > 0")]
    Tau(f64),
    #[error("{path}: no face with a non-zero area (nothing to sample or measure against)")]
    NoArea { path: PathBuf },
    #[error(
        "{path}: the bounding box has a zero diagonal (all vertices coincide) or an infinite one"
    )]
    ZeroDiagonal { path: PathBuf },
}

/// Distances from the samples of one mesh to the other surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DirectedDistances {
    /// Mean, median and max distance as fractions of the GT bounding-box diagonal.
    pub fraction_of_diagonal: Stats,
    /// The same in mesh units.
    pub mesh_units: Stats,
    /// Samples within τ (count / samples).
    pub within_tau: f64,
}

/// The result of [`mesh_accuracy`]; every distance is a fraction of `gt_bbox_diagonal` unless
/// named in mesh units (the text form prints percentages).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshAccuracyReport {
    pub mesh: String,
    pub gt: String,
    pub mesh_faces: usize,
    pub gt_faces: usize,
    /// Samples per mesh.
    pub samples: usize,
    pub seed: u64,
    /// Diagonal of the GT mesh's axis-aligned bounding box, mesh units: the unit of every
    /// fraction below.
    pub gt_bbox_diagonal: f64,
    /// τ as a fraction of the diagonal, and in mesh units.
    pub tau: f64,
    pub tau_mesh_units: f64,
    /// Predicted samples → GT surface; its `within_tau` is the precision.
    pub accuracy: DirectedDistances,
    /// GT samples → predicted surface; its `within_tau` is the recall.
    pub completeness: DirectedDistances,
    /// (mean accuracy + mean completeness) / 2, fraction of the diagonal.
    pub chamfer: f64,
    pub precision: f64,
    pub recall: f64,
    /// 2PR/(P + R); 0 when both are 0.
    pub fscore: f64,
}

/// Reads `mesh_path` and `gt_path` (OBJ, PLY, OFF, glTF) and evaluates [`mesh_accuracy`].
pub fn mesh_accuracy_files(
    mesh_path: &Path,
    gt_path: &Path,
    options: &MeshAccuracyOptions,
) -> Result<MeshAccuracyReport, MeshAccuracyError> {
    check_options(options)?;
    let mesh = read_mesh(mesh_path)?;
    let gt = read_mesh(gt_path)?;
    mesh_accuracy(&mesh, mesh_path, &gt, gt_path, options)
}

/// Checks the options a user gave before any file is read.
pub fn check_options(options: &MeshAccuracyOptions) -> Result<(), MeshAccuracyError> {
    if options.samples == 0 {
        return Err(MeshAccuracyError::Samples(options.samples));
    }
    if !(options.tau.is_finite() && options.tau > 0.0) {
        return Err(MeshAccuracyError::Tau(options.tau));
    }
    Ok(())
}

/// Accuracy, completeness, Chamfer and F-score of `mesh` against `gt`; the paths only name the
/// meshes in the report and in errors.
pub fn mesh_accuracy(
    mesh: &TriMesh,
    mesh_path: &Path,
    gt: &TriMesh,
    gt_path: &Path,
    options: &MeshAccuracyOptions,
) -> Result<MeshAccuracyReport, MeshAccuracyError> {
    check_options(options)?;
    let no_area = |path: &Path| MeshAccuracyError::NoArea {
        path: path.to_path_buf(),
    };
    let diagonal = bbox_diagonal(gt);
    if diagonal <= 0.0 || !diagonal.is_finite() {
        return Err(MeshAccuracyError::ZeroDiagonal {
            path: gt_path.to_path_buf(),
        });
    }
    let mesh_index = SurfaceIndex::new(mesh).ok_or_else(|| no_area(mesh_path))?;
    let gt_index = SurfaceIndex::new(gt).ok_or_else(|| no_area(gt_path))?;
    let mesh_samples =
        sample_surface(mesh, options.samples, options.seed, 0).ok_or_else(|| no_area(mesh_path))?;
    let gt_samples =
        sample_surface(gt, options.samples, options.seed, 1).ok_or_else(|| no_area(gt_path))?;
    let tau_units = options.tau * diagonal;
    let accuracy = directed(&mesh_samples, &gt_index, diagonal, tau_units);
    let completeness = directed(&gt_samples, &mesh_index, diagonal, tau_units);
    let (precision, recall) = (accuracy.within_tau, completeness.within_tau);
    let fscore = if precision + recall > 0.0 {
        2.0 * precision * recall / (precision + recall)
    } else {
        0.0
    };
    Ok(MeshAccuracyReport {
        mesh: mesh_path.display().to_string(),
        gt: gt_path.display().to_string(),
        mesh_faces: mesh.faces.len(),
        gt_faces: gt.faces.len(),
        samples: options.samples,
        seed: options.seed,
        gt_bbox_diagonal: diagonal,
        tau: options.tau,
        tau_mesh_units: tau_units,
        chamfer: 0.5
            * (accuracy.fraction_of_diagonal.mean + completeness.fraction_of_diagonal.mean),
        accuracy,
        completeness,
        precision,
        recall,
        fscore,
    })
}

fn directed(
    samples: &[[f64; 3]],
    target: &SurfaceIndex,
    diagonal: f64,
    tau_units: f64,
) -> DirectedDistances {
    let d: Vec<f64> = samples.par_iter().map(|&p| target.distance(p)).collect();
    let within = d.iter().filter(|&&x| x < tau_units).count();
    let fractions: Vec<f64> = d.iter().map(|x| x / diagonal).collect();
    DirectedDistances {
        fraction_of_diagonal: Stats::of(&fractions),
        mesh_units: Stats::of(&d),
        within_tau: within as f64 / d.len().max(1) as f64,
    }
}

/// Diagonal of the axis-aligned bounding box of the vertices used by faces (0 without faces).
pub fn bbox_diagonal(mesh: &TriMesh) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for f in &mesh.faces {
        for &v in f {
            if let Some(p) = mesh.positions.get(v as usize) {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
    }
    if lo[0] > hi[0] {
        return 0.0;
    }
    ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt()
}

/// `n` points uniform on the surface (a face chosen with probability ∝ area, a point uniform in
/// it by the square-root warp), from ChaCha8 seeded by `seed` on `stream`; deterministic.
/// `None` when the mesh has no area (faces out of range count as zero area).
pub fn sample_surface(mesh: &TriMesh, n: usize, seed: u64, stream: u64) -> Option<Vec<[f64; 3]>> {
    let nv = mesh.positions.len();
    let mut cumulative = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for (f, face) in mesh.faces.iter().enumerate() {
        let area = if face.iter().all(|&v| (v as usize) < nv) {
            0.5 * crate::mesh::trimesh::norm(mesh.face_normal_raw(f))
        } else {
            0.0
        };
        total += if area.is_finite() { area } else { 0.0 };
        cumulative.push(total);
    }
    if total <= 0.0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    let samples = (0..n)
        .map(|_| {
            let target = rng.gen::<f64>() * total;
            // The first face whose running total passes the target; zero-area faces are never
            // chosen since their running total equals the previous one.
            let f = cumulative
                .partition_point(|&c| c <= target)
                .min(mesh.faces.len() - 1);
            let [a, b, c] = mesh.faces[f].map(|v| mesh.positions[v as usize]);
            let (r1, r2): (f64, f64) = (rng.gen(), rng.gen());
            let s = r1.sqrt();
            let (wa, wb, wc) = (1.0 - s, s * (1.0 - r2), s * r2);
            [0, 1, 2].map(|k| wa * a[k] + wb * b[k] + wc * c[k])
        })
        .collect();
    Some(samples)
}

impl fmt::Display for MeshAccuracyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pct = |x: f64| format!("{:.4}%", 100.0 * x);
        writeln!(f, "mesh          {} ({} faces)", self.mesh, self.mesh_faces)?;
        writeln!(f, "gt            {} ({} faces)", self.gt, self.gt_faces)?;
        writeln!(
            f,
            "samples       {} per mesh (uniform by area, seed {})",
            self.samples, self.seed
        )?;
        writeln!(
            f,
            "distances     % of the GT bounding-box diagonal ({:.6} mesh units)",
            self.gt_bbox_diagonal
        )?;
        for (name, d) in [
            ("accuracy", &self.accuracy),
            ("completeness", &self.completeness),
        ] {
            let s = &d.fraction_of_diagonal;
            writeln!(
                f,
                "{name:<13} mean {}  median {}  max {}",
                pct(s.mean),
                pct(s.median),
                pct(s.max)
            )?;
        }
        writeln!(f, "chamfer       {}", pct(self.chamfer))?;
        writeln!(
            f,
            "F-score       {:.4} at tau {} ({:.6} mesh units): precision {:.4}, recall {:.4}",
            self.fscore,
            pct(self.tau),
            self.tau_mesh_units,
            self.precision,
            self.recall
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> TriMesh {
        TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn samples_are_deterministic_on_the_surface_and_uniform_by_area() {
        // Two faces of areas 1 and 3: a quarter of the samples on the first.
        let mesh = TriMesh::new(
            vec![
                [0.0; 3],
                [2.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [4.0, 0.0, 0.0],
                [2.0, 3.0, 0.0],
            ],
            vec![[0, 1, 2], [1, 3, 4]],
        );
        let a = sample_surface(&mesh, 20_000, 7, 0).unwrap();
        assert_eq!(a, sample_surface(&mesh, 20_000, 7, 0).unwrap());
        assert_ne!(a, sample_surface(&mesh, 20_000, 7, 1).unwrap());
        let index = SurfaceIndex::new(&mesh).unwrap();
        let on_first = a
            .iter()
            .filter(|p| p[0] + 2.0 * p[1] <= 2.0 + 1e-12)
            .count();
        let share = on_first as f64 / a.len() as f64;
        assert!((share - 0.25).abs() < 0.015, "{share}");
        assert!(a.iter().all(|&p| index.distance(p) < 1e-12));
        // Uniform within a face: the mean of the samples on the unit square is its centre.
        let s = sample_surface(&square(), 40_000, 1, 0).unwrap();
        let mean = [0, 1].map(|k| s.iter().map(|p| p[k]).sum::<f64>() / s.len() as f64);
        assert!((mean[0] - 0.5).abs() < 0.01 && (mean[1] - 0.5).abs() < 0.01);
    }

    #[test]
    fn a_plane_against_a_lifted_copy_is_off_by_the_lift() {
        let gt = square();
        let mut lifted = square();
        for p in &mut lifted.positions {
            p[2] = 0.05;
        }
        let options = MeshAccuracyOptions {
            samples: 2000,
            tau: 0.01,
            seed: 0,
        };
        let r = mesh_accuracy(&lifted, Path::new("a"), &gt, Path::new("gt"), &options).unwrap();
        let d = 0.05 / 2f64.sqrt();
        assert!((r.accuracy.fraction_of_diagonal.mean - d).abs() < 1e-12);
        assert!((r.completeness.fraction_of_diagonal.max - d).abs() < 1e-12);
        assert!((r.chamfer - d).abs() < 1e-12);
        assert_eq!((r.precision, r.recall, r.fscore), (0.0, 0.0, 0.0));
        let loose = MeshAccuracyOptions {
            tau: 0.05,
            ..options
        };
        let r = mesh_accuracy(&lifted, Path::new("a"), &gt, Path::new("gt"), &loose).unwrap();
        assert_eq!((r.precision, r.recall, r.fscore), (1.0, 1.0, 1.0));
    }

    #[test]
    fn bad_options_and_flat_meshes_are_refused() {
        let gt = square();
        let p = Path::new("m.obj");
        for options in [
            MeshAccuracyOptions {
                samples: 0,
                ..Default::default()
            },
            MeshAccuracyOptions {
                tau: f64::NAN,
                ..Default::default()
            },
            MeshAccuracyOptions {
                tau: 0.0,
                ..Default::default()
            },
        ] {
            assert!(mesh_accuracy(&gt, p, &gt, p, &options).is_err());
        }
        let line = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let e = mesh_accuracy(&line, p, &gt, Path::new("gt.obj"), &Default::default())
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("m.obj: no face with a non-zero area"), "{e}");
        let point = TriMesh::new(vec![[1.0; 3]; 3], vec![[0, 1, 2]]);
        let e = mesh_accuracy(&gt, p, &point, Path::new("gt.obj"), &Default::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("gt.obj") && e.contains("zero diagonal"), "{e}");
    }
}
