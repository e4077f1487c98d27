//! The mesh step on the CPU, in f64 (SPEC §5): Gaussians → pivots → marching tetrahedra → the
//! mesh, and back from vertex gradients to the Gaussians' means, log-scales, quaternions and the
//! SDF logits. The rasterization between the two halves is the GPU's (or, in tests, the f64
//! reference's); [`image_losses`] turns its images and the splats' depth into L_MD, L_MN and
//! their cotangents.
//!
//! # The SDF parametrization (SPEC §5, MILo)
//! Each pivot holds a logit `x`; occupancy `o = sigmoid(x)`, `sdf = −(o − 0.5)·2/0.99` (so the
//! occupancy band [0.005, 0.995] is sdf [−1, 1]); sdf > 0 is free space. A TSDF value in
//! [−1, 1] resets the logit through the inverse ([`logit_from_sdf`]).
//!
//! # Pivot scales
//! The pivots use the 3D-filtered scale `s̃² = s² + i²` (`i = filter_3d · z/f` of the nearest
//! camera) and the subset correction `−ln(n_sub/N)/3` on the log-scale, as `glomesh mesh` does
//! ([`crate::surface::pivots_of`]); so `∂ log s̃ / ∂ log s = s² / (s² + i²)`.

use nalgebra::Vector3;

use crate::mesh::marching_tets::{marching_tets, marching_tets_vjp, MarchingTetsOutput};
use crate::mesh::pivots::{gaussian_pivots, gaussian_pivots_vjp, PIVOTS_PER_GAUSSIAN};
use crate::mesh::raster::{
    depth_loss, depth_normals, depth_normals_vjp, normal_loss, MeshLossOptions, MeshRasterError,
    Pinhole, NO_TRIANGLE,
};
use crate::mesh::{MarchingTetsOptions, MeshError};
use crate::surface::{filtered_log_scale, sampling_interval, SurfaceView};

/// `2 / 0.99`: the slope of sdf in occupancy (SPEC §5).
const SDF_PER_OCCUPANCY: f64 = 2.0 / 0.99;

/// The SDF of a pivot's logit.
pub fn sdf_from_logit(x: f64) -> f64 {
    let o = 1.0 / (1.0 + (-x).exp());
    -(o - 0.5) * SDF_PER_OCCUPANCY
}

/// `d sdf / d x`.
pub fn sdf_from_logit_derivative(x: f64) -> f64 {
    let o = 1.0 / (1.0 + (-x).exp());
    -SDF_PER_OCCUPANCY * o * (1.0 - o)
}

/// The logit whose SDF is `sdf`, clamped to the occupancy band [0.005, 0.995].
pub fn logit_from_sdf(sdf: f64) -> f64 {
    let o = (0.5 - sdf / SDF_PER_OCCUPANCY).clamp(0.005, 0.995);
    (o / (1.0 - o)).ln()
}

/// The Gaussians' geometry as the trainer's flat f32 groups (3, 3 and 4 per Gaussian).
#[derive(Clone, Copy)]
pub struct Geometry<'a> {
    pub means: &'a [f32],
    pub log_scales: &'a [f32],
    pub quats: &'a [f32],
}

impl Geometry<'_> {
    pub fn len(&self) -> usize {
        self.means.len() / 3
    }

    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    fn mean(&self, i: usize) -> [f64; 3] {
        std::array::from_fn(|a| f64::from(self.means[3 * i + a]))
    }

    fn log_scale(&self, i: usize) -> [f64; 3] {
        std::array::from_fn(|a| f64::from(self.log_scales[3 * i + a]))
    }

    fn quat(&self, i: usize) -> [f64; 4] {
        std::array::from_fn(|a| f64::from(self.quats[4 * i + a]))
    }
}

/// Indices of at most `max` Gaussians, the most opaque ([`crate::surface::most_opaque`]).
pub fn select_used(opacity_logits: &[f32], max: usize) -> Vec<usize> {
    crate::surface::most_opaque(opacity_logits, max)
}

/// The pivots of the used Gaussians (9 each, in [`gaussian_pivots`] order) and what their
/// backward needs.
#[derive(Clone, Debug, Default)]
pub struct PivotSet {
    pub positions: Vec<[f64; 3]>,
    /// Per pivot: its Gaussian's largest filtered 3σ extent (the edge filter's scale).
    pub extent: Vec<f64>,
    /// Per used Gaussian: the log-scale the pivots use (filtered, subset-corrected).
    filtered_log_scale: Vec<[f64; 3]>,
    /// Per used Gaussian: `∂ log s̃ / ∂ log s` per axis.
    filter_slope: Vec<[f64; 3]>,
}

/// The 3D filter's interval `filter_3d · z/f` of each Gaussian in `used`. Held fixed between
/// tetrahedralizations, as Mip-Splatting recomputes its filter only now and then: it gets no
/// gradient.
pub fn filter_intervals(
    geometry: &Geometry<'_>,
    used: &[usize],
    views: &[SurfaceView],
    filter_3d: f64,
) -> Vec<f64> {
    used.iter()
        .map(|&i| filter_3d * sampling_interval(&Vector3::from(geometry.mean(i)), views))
        .collect()
}

/// The pivots of `used` (module docs: filtered scales with `intervals` per used Gaussian,
/// the subset correction).
pub fn pivot_set(geometry: &Geometry<'_>, used: &[usize], intervals: &[f64]) -> PivotSet {
    let offset = crate::mesh::pivots::subset_log_scale_offset(used.len(), geometry.len());
    pivot_set_with_offset(geometry, used, intervals, offset)
}

/// As [`pivot_set`] with the subset correction `offset` given: the SDF resets place every
/// Gaussian's pivots as the used subset's are placed, so that a value belongs to the point
/// the phase (and `glomesh mesh` with the same budget) puts its pivot at.
pub fn pivot_set_with_offset(
    geometry: &Geometry<'_>,
    used: &[usize],
    intervals: &[f64],
    offset: f64,
) -> PivotSet {
    let mut out = PivotSet::default();
    for (&i, &interval) in used.iter().zip(intervals) {
        let f = filtered_log_scale(geometry.log_scale(i), interval, offset);
        for p in gaussian_pivots(geometry.mean(i), f.log_scale, geometry.quat(i)) {
            out.positions.push(p);
            out.extent.push(f.extent);
        }
        out.filtered_log_scale.push(f.log_scale);
        out.filter_slope.push(f.slope);
    }
    out
}

/// The SDF of the used Gaussians' pivots from the logit group (9 per Gaussian).
pub fn used_sdf(sdf_logits: &[f32], used: &[usize]) -> Vec<f64> {
    used.iter()
        .flat_map(|&i| {
            (0..PIVOTS_PER_GAUSSIAN).map(move |j| sdf_from_logit(f64::from(sdf_logits[9 * i + j])))
        })
        .collect()
}

/// The mesh of the zero level set (marching tets, the edge filter when `edge_filter`).
pub fn extract(
    pivots: &PivotSet,
    sdf: &[f64],
    tets: &[[u32; 4]],
    edge_filter: bool,
) -> Result<MarchingTetsOutput, MeshError> {
    let options = MarchingTetsOptions {
        edge_filter_scales: edge_filter.then(|| pivots.extent.clone()),
    };
    marching_tets(&pivots.positions, sdf, tets, &options)
}

/// L_MD and L_MN of one view and their cotangents.
#[derive(Clone, Debug, Default)]
pub struct ImageLosses {
    pub depth: f64,
    pub normal: f64,
    /// Pixels the mesh covers.
    pub covered: usize,
    pub grad_mesh_depth: Vec<f64>,
    pub grad_mesh_normal: Vec<[f64; 3]>,
    /// `∂(L_MD + L_MN)/∂D_S`, the splats' median depth (the normal loss through
    /// [`depth_normals_vjp`]).
    pub grad_splat_depth: Vec<f64>,
}

/// The mesh losses of a view (SPEC §5): the mesh's per-pixel `triangle`, `mesh_depth` and
/// `mesh_normal` (camera frame) against the splats' median depth `splat_depth`.
///
/// A pixel counts where the mesh covers it (MILo's mask) and the splats have a median depth
/// there: the renderer writes 0 where the transmittance never falls to 0.5 (background), and
/// pulling the mesh to depth 0 there would drag it to the camera. The normal loss also needs
/// the 4 neighbours' depths (its finite differences).
pub fn image_losses(
    triangle: &[u32],
    mesh_depth: &[f64],
    mesh_normal: &[[f64; 3]],
    splat_depth: &[f64],
    camera: &Pinhole,
    options: &MeshLossOptions,
) -> Result<ImageLosses, MeshRasterError> {
    let (w, n) = (camera.width, splat_depth.len());
    let has_depth = |p: usize| splat_depth[p] > 0.0;
    let mask: Vec<bool> = (0..triangle.len().min(n))
        .map(|p| triangle[p] != NO_TRIANGLE && has_depth(p))
        .collect();
    let normal_mask: Vec<bool> = (0..mask.len())
        .map(|p| {
            mask[p]
                && p >= w
                && p + w < n
                && p % w > 0
                && p % w + 1 < w
                && [p - 1, p + 1, p - w, p + w].into_iter().all(has_depth)
        })
        .collect();
    let depth = depth_loss(mesh_depth, splat_depth, &mask, options)?;
    let splat_normal = depth_normals(splat_depth, camera)?;
    let normal = normal_loss(mesh_normal, &splat_normal, &normal_mask, options)?;
    let through_normals = depth_normals_vjp(splat_depth, camera, &normal.grad_splat_normal)?;
    let grad_splat_depth = depth
        .grad_splat_depth
        .iter()
        .zip(&through_normals)
        .map(|(a, b)| a + b)
        .collect();
    Ok(ImageLosses {
        depth: depth.value,
        normal: normal.value,
        covered: mask.iter().filter(|&&m| m).count(),
        grad_mesh_depth: depth.grad_mesh_depth,
        grad_mesh_normal: normal.grad_mesh_normal,
        grad_splat_depth,
    })
}

/// Gradients of the mesh step for every Gaussian (zero where unused), in the groups' layout.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianGrads {
    pub means: Vec<f64>,
    pub log_scales: Vec<f64>,
    pub quats: Vec<f64>,
    pub sdf_logits: Vec<f64>,
}

/// From `d_vertices` (∂L/∂ each mesh vertex, world frame) back to the Gaussians (module docs).
pub fn backward(
    geometry: &Geometry<'_>,
    sdf_logits: &[f32],
    used: &[usize],
    pivots: &PivotSet,
    surface: &MarchingTetsOutput,
    d_vertices: &[[f64; 3]],
) -> Result<GaussianGrads, MeshError> {
    let n = geometry.len();
    let sdf = used_sdf(sdf_logits, used);
    let (d_sdf, d_pivots) = marching_tets_vjp(&pivots.positions, &sdf, surface, d_vertices)?;
    let mut out = GaussianGrads {
        means: vec![0.0; 3 * n],
        log_scales: vec![0.0; 3 * n],
        quats: vec![0.0; 4 * n],
        sdf_logits: vec![0.0; 9 * n],
    };
    for (k, &i) in used.iter().enumerate() {
        let block = 9 * k..9 * k + 9;
        let d: [[f64; 3]; 9] = std::array::from_fn(|j| d_pivots[block.start + j]);
        let g = gaussian_pivots_vjp(
            geometry.mean(i),
            pivots.filtered_log_scale[k],
            geometry.quat(i),
            &d,
        );
        for a in 0..3 {
            out.means[3 * i + a] = g.d_mean[a];
            out.log_scales[3 * i + a] = g.d_log_scale[a] * pivots.filter_slope[k][a];
        }
        out.quats[4 * i..4 * i + 4].copy_from_slice(&g.d_quat);
        for j in 0..PIVOTS_PER_GAUSSIAN {
            let x = f64::from(sdf_logits[9 * i + j]);
            out.sdf_logits[9 * i + j] = d_sdf[block.start + j] * sdf_from_logit_derivative(x);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
