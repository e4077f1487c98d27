//! MILo's mesh losses (SPEC §5), f64 references with every cotangent, for the mesh phase of
//! training to wire in (the GPU versions come with that wiring):
//!
//! - `L_MD = w_D · mean_p( mask_p · log(1 + |D_M − D_S| / scale) )`: mesh depth `D_M` against
//!   the splats' median depth `D_S`;
//! - `L_MN = w_N · mean_p( mask_p · (1 − |N_M · N_S|) )`: mesh face normal `N_M` against
//!   `N_S`, the normal of the splats' depth map from its finite differences
//!   ([`depth_normals`]).
//!
//! The mean is over **all** `H·W` pixels (MILo divides by the image size, not the mask count);
//! MILo's mask is "the mesh covers the pixel" (its antialiased mesh depth > 0). `|x|` uses the
//! subgradient 0 at 0, as torch's `abs` does.
//!
//! # Normals from depth ([`depth_normals`], 2DGS/MILo `depth_to_normal`)
//! Each pixel's depth is back-projected to `X = D·r` (camera frame, `r` the pixel-centre ray with
//! z = 1), and at interior pixels `n = (X[i, j+1] − X[i, j−1]) × (X[i+1, j] − X[i−1, j])`
//! (central differences down × across, which faces the camera: a fronto-parallel plane gives
//! `−z`), `N = n / max(|n|, 1e-12)` (torch `F.normalize`). Border pixels get `N = 0`, as
//! MILo's map leaves them: masked border pixels add a constant 1 to `L_MN`, with no gradient.

use nalgebra::Vector3;

use super::{MeshRasterError, Pinhole};
use crate::mesh::raster::reference::pixel_ray;

/// `F.normalize`'s floor on the norm.
const NORMALIZE_EPS: f64 = 1e-12;

/// Weights and scale of the mesh losses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshLossOptions {
    /// `w_D`, weight of the depth loss; unitless. MILo `lambda_mesh_depth` 0.05 (SPEC §5).
    pub depth_weight: f64,
    /// `w_N`, weight of the normal loss; unitless. MILo `lambda_mesh_normal` 0.05 (SPEC §5).
    pub normal_weight: f64,
    /// Depth difference scale, scene units: MILo uses `spatial_lr_scale` (the cameras' extent);
    /// the trainer passes its scene extent. Default 1.
    pub depth_scale: f64,
}

impl Default for MeshLossOptions {
    fn default() -> Self {
        Self {
            depth_weight: 0.05,
            normal_weight: 0.05,
            depth_scale: 1.0,
        }
    }
}

/// `L_MD` and its cotangents per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthLoss {
    pub value: f64,
    /// `∂L_MD/∂D_M`.
    pub grad_mesh_depth: Vec<f64>,
    /// `∂L_MD/∂D_S` (the negative of the mesh side).
    pub grad_splat_depth: Vec<f64>,
}

/// `L_MN` and its cotangents per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalLoss {
    pub value: f64,
    /// `∂L_MN/∂N_M`.
    pub grad_mesh_normal: Vec<[f64; 3]>,
    /// `∂L_MN/∂N_S`; [`depth_normals_vjp`] takes it on to the splats' depth.
    pub grad_splat_normal: Vec<[f64; 3]>,
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), MeshRasterError> {
    if got == expected {
        Ok(())
    } else {
        Err(MeshRasterError::Shape {
            what,
            got,
            expected,
        })
    }
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `L_MD` (module docs). All slices are per pixel, the same length.
pub fn depth_loss(
    mesh_depth: &[f64],
    splat_depth: &[f64],
    mask: &[bool],
    options: &MeshLossOptions,
) -> Result<DepthLoss, MeshRasterError> {
    let n = mesh_depth.len();
    check_len("splat depth", splat_depth.len(), n)?;
    check_len("mask", mask.len(), n)?;
    if !(options.depth_scale > 0.0 && options.depth_scale.is_finite()) {
        return Err(MeshRasterError::Camera(format!(
            "depth scale {}: need a finite value > 0",
            options.depth_scale
        )));
    }
    let per_pixel = options.depth_weight / n.max(1) as f64;
    let s = options.depth_scale;
    let mut value = 0.0;
    let mut grad_mesh_depth = vec![0.0; n];
    for p in (0..n).filter(|&p| mask[p]) {
        let d = mesh_depth[p] - splat_depth[p];
        value += (d.abs() / s).ln_1p();
        grad_mesh_depth[p] = per_pixel * sign(d) / (s + d.abs());
    }
    let grad_splat_depth = grad_mesh_depth.iter().map(|g| -g).collect();
    Ok(DepthLoss {
        value: per_pixel * value,
        grad_mesh_depth,
        grad_splat_depth,
    })
}

/// `L_MN` (module docs). `mesh_normal` and `splat_normal` are per pixel, used as given (the
/// rasterizer's normals are unit, [`depth_normals`]' unit or 0).
pub fn normal_loss(
    mesh_normal: &[[f64; 3]],
    splat_normal: &[[f64; 3]],
    mask: &[bool],
    options: &MeshLossOptions,
) -> Result<NormalLoss, MeshRasterError> {
    let n = mesh_normal.len();
    check_len("splat normals", splat_normal.len(), n)?;
    check_len("mask", mask.len(), n)?;
    let per_pixel = options.normal_weight / n.max(1) as f64;
    let mut value = 0.0;
    let mut grad_mesh_normal = vec![[0.0; 3]; n];
    let mut grad_splat_normal = vec![[0.0; 3]; n];
    for p in (0..n).filter(|&p| mask[p]) {
        let (m, s) = (
            Vector3::from(mesh_normal[p]),
            Vector3::from(splat_normal[p]),
        );
        let dot = m.dot(&s);
        value += 1.0 - dot.abs();
        let g = -per_pixel * sign(dot);
        grad_mesh_normal[p] = (s * g).into();
        grad_splat_normal[p] = (m * g).into();
    }
    Ok(NormalLoss {
        value: per_pixel * value,
        grad_mesh_normal,
        grad_splat_normal,
    })
}

fn back_project(depth: &[f64], camera: &Pinhole) -> Vec<Vector3<f64>> {
    (0..depth.len())
        .map(|p| pixel_ray(camera, p % camera.width, p / camera.width) * depth[p])
        .collect()
}

/// Interior pixels `(i, j)`, `1 ≤ i < W − 1`, `1 ≤ j < H − 1`, with their pixel index.
fn interior(camera: &Pinhole) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    let (w, h) = (camera.width, camera.height);
    (1..h.saturating_sub(1))
        .flat_map(move |j| (1..w.saturating_sub(1)).map(move |i| (i, j, j * w + i)))
}

/// The unnormalized normal's two central differences at interior pixel `p`.
fn differences(points: &[Vector3<f64>], p: usize, width: usize) -> (Vector3<f64>, Vector3<f64>) {
    let across = points[p + 1] - points[p - 1];
    let down = points[p + width] - points[p - width];
    (down, across)
}

/// Camera-frame normals of a depth map from its finite differences (module docs); 0 on the
/// border. `depth` is row-major, `camera.width·camera.height` entries.
pub fn depth_normals(depth: &[f64], camera: &Pinhole) -> Result<Vec<[f64; 3]>, MeshRasterError> {
    check_len("depth map", depth.len(), camera.width * camera.height)?;
    let points = back_project(depth, camera);
    let mut out = vec![[0.0; 3]; depth.len()];
    for (_, _, p) in interior(camera) {
        let (down, across) = differences(&points, p, camera.width);
        let n = down.cross(&across);
        out[p] = (n / n.norm().max(NORMALIZE_EPS)).into();
    }
    Ok(out)
}

/// `∂L/∂depth` from `∂L/∂N` of [`depth_normals`] (the border's cotangents are ignored: those
/// normals are constant 0).
pub fn depth_normals_vjp(
    depth: &[f64],
    camera: &Pinhole,
    grad_normal: &[[f64; 3]],
) -> Result<Vec<f64>, MeshRasterError> {
    let pixels = camera.width * camera.height;
    check_len("depth map", depth.len(), pixels)?;
    check_len("normal cotangents", grad_normal.len(), pixels)?;
    let points = back_project(depth, camera);
    let mut grad_points = vec![Vector3::zeros(); pixels];
    for (_, _, p) in interior(camera) {
        let g = Vector3::from(grad_normal[p]);
        if g == Vector3::zeros() {
            continue;
        }
        let (down, across) = differences(&points, p, camera.width);
        let n = down.cross(&across);
        let length = n.norm();
        let g_n = if length > NORMALIZE_EPS {
            let unit = n / length;
            (g - unit * unit.dot(&g)) / length
        } else {
            g / NORMALIZE_EPS
        };
        let g_down = across.cross(&g_n);
        let g_across = g_n.cross(&down);
        grad_points[p + 1] += g_across;
        grad_points[p - 1] -= g_across;
        grad_points[p + camera.width] += g_down;
        grad_points[p - camera.width] -= g_down;
    }
    Ok((0..pixels)
        .map(|p| pixel_ray(camera, p % camera.width, p / camera.width).dot(&grad_points[p]))
        .collect())
}

#[cfg(test)]
mod tests;
