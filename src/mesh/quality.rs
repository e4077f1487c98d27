//! Mesh quality report (SPEC §6): triangle mean ratio, degenerate faces by class, gradation,
//! topology, self-intersections; and the tet mean ratio of a tetrahedralization.

use serde::{Deserialize, Serialize};

use super::face_class::{classify_face, FaceThresholds};
use super::self_intersect::{self_intersections, SelfIntersections};
use super::trimesh::{
    boundary_and_non_manifold_edges, connected_components, cross, dot, edge_faces, norm, sub,
    TriMesh,
};

/// Thresholds and binning of [`quality_report`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityOptions {
    /// A face is a needle when longest/shortest edge ≥ this (dimensionless); 10 (SPEC §6,
    /// as CGAL `PMP::is_needle_triangle_face` is commonly called).
    pub needle_ratio: f64,
    /// A face is a cap when its largest angle ≥ this, in degrees; 160 (SPEC §6, CGAL
    /// `PMP::is_cap_triangle_face` with cos threshold cos 160°).
    pub cap_angle_deg: f64,
    /// Number of equal bins of the S3 histogram on [0, 1]; 10.
    pub s3_bins: usize,
    /// Number of Gaussians the mesh came from, for faces per Gaussian (SPEC §6); None: omitted.
    pub gaussian_count: Option<usize>,
    /// Count self-intersecting face pairs ([`super::self_intersect`]); true. Costs one BVH
    /// self-traversal and an exact test per pair of overlapping face boxes.
    pub self_intersections: bool,
}

impl QualityOptions {
    /// The thresholds as the exact face predicates take them: ratio and [`Self::cap_cos`], the
    /// same values the CGAL cross-check hands to CGAL.
    pub fn face_thresholds(&self) -> FaceThresholds {
        FaceThresholds::new(self.needle_ratio, self.cap_cos())
    }

    /// cos(cap angle); for angles ≥ 90° clamped to ≤ 0, since cos(π/2) rounds to +6e-17 and
    /// CGAL takes a cosine in [−1, 0].
    pub fn cap_cos(&self) -> f64 {
        let c = self.cap_angle_deg.to_radians().cos();
        if self.cap_angle_deg >= 90.0 {
            c.min(0.0)
        } else {
            c
        }
    }
}

impl Default for QualityOptions {
    fn default() -> Self {
        Self {
            needle_ratio: 10.0,
            cap_angle_deg: 160.0,
            s3_bins: 10,
            gaussian_count: None,
            self_intersections: true,
        }
    }
}

/// Histogram and summary of the triangle mean ratio S3 = 4√3·A/(l₁² + l₂² + l₃²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct S3Stats {
    /// Counts per bin; bin b covers [b/n, (b+1)/n), the last bin includes 1.
    pub histogram: Vec<u64>,
    /// Smallest S3 (0 when there are no valid faces).
    pub min: f64,
    /// Mean S3 (0 when there are no valid faces).
    pub mean: f64,
}

/// Degenerate faces by class. Classes are exclusive, tested in this order: collinear, needle,
/// cap (a collinear face is not also counted as needle or cap; a needle not also as cap). Every
/// test is exact ([`super::face_class`]: CGAL's definitions, decided without rounding error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DegenerateFaces {
    /// Faces whose three vertices are exactly collinear (including repeated vertices).
    pub collinear: usize,
    /// The exact test used for `collinear`.
    pub collinear_test: String,
    /// Non-collinear faces with longest/shortest edge ≥ `needle_ratio`.
    pub needle: usize,
    /// The needle threshold used.
    pub needle_ratio: f64,
    /// Other faces with largest angle ≥ `cap_angle_deg`.
    pub cap: usize,
    /// The cap threshold used, degrees.
    pub cap_angle_deg: f64,
    /// (collinear + needle + cap) / valid faces (0 without faces).
    pub fraction: f64,
}

/// Size gradation over pairs of faces sharing an edge: max(h_a, h_b)/min(h_a, h_b), h = √area.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gradation {
    /// Pairs with both areas > 0 (those the statistics use).
    pub pairs: usize,
    /// Pairs left out because one face has zero area (ratio infinite).
    pub pairs_with_zero_area: usize,
    /// Mean ratio (1 without pairs).
    pub mean: f64,
    /// 99th percentile, nearest rank (1 without pairs).
    pub p99: f64,
    /// Largest ratio (1 without pairs).
    pub max: f64,
}

/// The quality report of a triangle mesh (SPEC §6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityReport {
    pub vertex_count: usize,
    pub face_count: usize,
    /// Faces per Gaussian when `QualityOptions::gaussian_count` is set.
    pub faces_per_gaussian: Option<f64>,
    /// Faces with an index ≥ vertex_count; left out of every other statistic.
    pub faces_out_of_range: usize,
    /// Faces with a non-finite vertex coordinate; left out of every other statistic.
    pub faces_non_finite: usize,
    pub s3: S3Stats,
    pub degenerate: DegenerateFaces,
    pub gradation: Gradation,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with three or more faces.
    pub non_manifold_edges: usize,
    /// Connected components of the faces (through shared vertices).
    pub components: usize,
    /// Pairs of faces that intersect beyond the vertices they share; None when not computed
    /// (`QualityOptions::self_intersections` off).
    #[serde(default)]
    pub self_intersections: Option<SelfIntersections>,
}

/// Triangle mean ratio S3 = 4√3·A/(l₁² + l₂² + l₃²): 1 for equilateral, 0 for degenerate.
pub fn triangle_mean_ratio(p: [[f64; 3]; 3]) -> f64 {
    let area = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
    let l2: f64 = (0..3)
        .map(|k| dot(sub(p[(k + 1) % 3], p[k]), sub(p[(k + 1) % 3], p[k])))
        .sum();
    if l2 > 0.0 {
        4.0 * 3f64.sqrt() * area / l2
    } else {
        0.0
    }
}

/// Exact collinearity: the cross product (p1 − p0) × (p2 − p0) is exactly zero iff its three
/// components are, and each component is the orientation determinant of a coordinate-plane
/// projection, which `robust::orient2d` evaluates with an exact sign.
pub fn is_collinear_exact(p: [[f64; 3]; 3]) -> bool {
    [(0, 1), (1, 2), (2, 0)].iter().all(|&(a, b)| {
        let c = |v: [f64; 3]| robust::Coord { x: v[a], y: v[b] };
        robust::orient2d(c(p[0]), c(p[1]), c(p[2])) == 0.0
    })
}

const COLLINEAR_TEST: &str =
    "exact: robust::orient2d of the xy, yz and zx projections all zero (cross product exactly 0)";

/// The quality report of `mesh`. Never panics: faces with out-of-range indices or non-finite
/// vertices are counted and excluded.
pub fn quality_report(mesh: &TriMesh, options: &QualityOptions) -> QualityReport {
    let nv = mesh.positions.len();
    let finite: Vec<bool> = mesh
        .positions
        .iter()
        .map(|p| p.iter().all(|c| c.is_finite()))
        .collect();
    let mut faces_out_of_range = 0;
    let mut faces_non_finite = 0;
    let mut valid: Vec<[u32; 3]> = Vec::with_capacity(mesh.faces.len());
    for f in &mesh.faces {
        if f.iter().any(|&v| v as usize >= nv) {
            faces_out_of_range += 1;
        } else if f.iter().any(|&v| !finite[v as usize]) {
            faces_non_finite += 1;
        } else {
            valid.push(*f);
        }
    }
    let bins = options.s3_bins.max(1);
    let mut histogram = vec![0u64; bins];
    let (mut s3_min, mut s3_sum) = (f64::INFINITY, 0.0);
    let (mut collinear, mut needle, mut cap) = (0, 0, 0);
    let thresholds = options.face_thresholds();
    for f in &valid {
        let p = f.map(|v| mesh.positions[v as usize]);
        let s3 = triangle_mean_ratio(p);
        s3_min = s3_min.min(s3);
        s3_sum += s3;
        histogram[((s3 * bins as f64) as usize).min(bins - 1)] += 1;
        let flags = classify_face(p, &thresholds);
        if flags.collinear {
            collinear += 1;
        } else if flags.needle {
            needle += 1;
        } else if flags.cap {
            cap += 1;
        }
    }
    let nf = valid.len();
    let (ratios, pairs_with_zero_area) = size_ratios(&mesh.positions, &valid);
    let gradation = if ratios.is_empty() {
        Gradation {
            pairs: 0,
            pairs_with_zero_area,
            mean: 1.0,
            p99: 1.0,
            max: 1.0,
        }
    } else {
        let rank = ((0.99 * ratios.len() as f64).ceil() as usize).clamp(1, ratios.len());
        Gradation {
            pairs: ratios.len(),
            pairs_with_zero_area,
            mean: ratios.iter().sum::<f64>() / ratios.len() as f64,
            p99: ratios[rank - 1],
            max: ratios[ratios.len() - 1],
        }
    };
    let (boundary_edges, non_manifold_edges) = boundary_and_non_manifold_edges(&valid);
    QualityReport {
        vertex_count: nv,
        face_count: mesh.faces.len(),
        faces_per_gaussian: options
            .gaussian_count
            .filter(|&g| g > 0)
            .map(|g| mesh.faces.len() as f64 / g as f64),
        faces_out_of_range,
        faces_non_finite,
        s3: S3Stats {
            histogram,
            min: if nf > 0 { s3_min } else { 0.0 },
            mean: if nf > 0 { s3_sum / nf as f64 } else { 0.0 },
        },
        degenerate: DegenerateFaces {
            collinear,
            collinear_test: COLLINEAR_TEST.to_string(),
            needle,
            needle_ratio: options.needle_ratio,
            cap,
            cap_angle_deg: options.cap_angle_deg,
            fraction: if nf > 0 {
                (collinear + needle + cap) as f64 / nf as f64
            } else {
                0.0
            },
        },
        gradation,
        boundary_edges,
        non_manifold_edges,
        components: connected_components(nv, &valid),
        self_intersections: options.self_intersections.then(|| self_intersections(mesh)),
    }
}

/// Size ratios max(h_a, h_b)/min(h_a, h_b), h = √area, over every pair of faces sharing an
/// edge, sorted ascending; and the number of pairs left out because a face has zero area.
/// `faces` must index `positions`.
pub fn size_ratios(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> (Vec<f64>, usize) {
    let h: Vec<f64> = faces
        .iter()
        .map(|f| {
            let p = f.map(|v| positions[v as usize]);
            (0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])))).sqrt()
        })
        .collect();
    let mut ratios = Vec::new();
    let mut pairs_with_zero_area = 0;
    for e in edge_faces(faces) {
        for x in 0..e.faces.len() {
            for y in x + 1..e.faces.len() {
                let (a, b) = (h[e.faces[x] as usize], h[e.faces[y] as usize]);
                if a > 0.0 && b > 0.0 {
                    ratios.push(a.max(b) / a.min(b));
                } else {
                    pairs_with_zero_area += 1;
                }
            }
        }
    }
    ratios.sort_by(f64::total_cmp);
    (ratios, pairs_with_zero_area)
}

/// Tet mean ratio 12·(3|V|)^{2/3}/Σ₆ l² (1 for the regular tet, 0 for a flat one).
pub fn tet_mean_ratio(p: [[f64; 3]; 4]) -> f64 {
    let vol = dot(sub(p[1], p[0]), cross(sub(p[2], p[0]), sub(p[3], p[0]))).abs() / 6.0;
    let mut l2 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            let d = sub(p[i], p[j]);
            l2 += dot(d, d);
        }
    }
    if l2 > 0.0 {
        12.0 * (3.0 * vol).powf(2.0 / 3.0) / l2
    } else {
        0.0
    }
}

/// Statistics of the tet mean ratio over a tetrahedralization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TetQuality {
    pub tet_count: usize,
    /// Tets left out: an index past the positions or a non-finite vertex.
    pub tets_skipped: usize,
    pub min: f64,
    pub mean: f64,
    /// Counts on [0, 1] in `bins` equal bins (last includes 1).
    pub histogram: Vec<u64>,
}

/// Tet mean ratio statistics of `tets` over `positions`, `bins` histogram bins.
pub fn tet_quality(positions: &[[f64; 3]], tets: &[[u32; 4]], bins: usize) -> TetQuality {
    let bins = bins.max(1);
    let mut histogram = vec![0u64; bins];
    let (mut min, mut sum, mut n, mut bad) = (f64::INFINITY, 0.0, 0usize, 0usize);
    for t in tets {
        if t.iter().any(|&v| v as usize >= positions.len()) {
            bad += 1;
            continue;
        }
        let q = tet_mean_ratio(t.map(|v| positions[v as usize]));
        if !q.is_finite() {
            bad += 1;
            continue;
        }
        min = min.min(q);
        sum += q;
        n += 1;
        histogram[((q * bins as f64) as usize).min(bins - 1)] += 1;
    }
    TetQuality {
        tet_count: tets.len(),
        tets_skipped: bad,
        min: if n > 0 { min } else { 0.0 },
        mean: if n > 0 { sum / n as f64 } else { 0.0 },
        histogram,
    }
}
