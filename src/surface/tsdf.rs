//! Truncated signed distance of points from depth maps (TSDF fusion, Curless & Levoy), the
//! initial SDF of the pivots (SPEC §5: fused from the splats' median-depth renders).
//!
//! For a point at camera depth `z` that projects to a pixel with depth `D`, the view says
//! `d = (D − z) / τ` clamped to [−1, 1]: positive in front of the surface (free space, the
//! marching-tets convention), negative behind it. A view where `d < −1` saw the point hidden
//! behind a surface at least `τ` in front of it and says nothing (the classic truncation: the
//! far side of a wall is not known to be solid). A pixel whose opacity is below `min_alpha`
//! saw through the point to the background: free, `+1`. The point's value is the mean of the
//! views that said something; a point no view says anything about is `+1` (free: no surface is
//! made where nothing was seen), and a point every view saw hidden is `−1` (inside).

use nalgebra::{Isometry3, Point3};

use crate::splat::camera::Pinhole;

/// One depth map: the camera and, per pixel (row-major), the depth along the optical axis and
/// the opacity.
pub struct DepthView<'a> {
    pub cam_from_world: Isometry3<f64>,
    pub camera: Pinhole,
    pub depth: &'a [f64],
    pub alpha: &'a [f64],
}

/// What the fusion saw of each point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TsdfStats {
    /// Points some view said something about.
    pub observed: usize,
    /// Points every view that saw them saw hidden (set to −1).
    pub hidden: usize,
    /// Points no view saw (set to +1).
    pub unseen: usize,
}

/// The TSDF of `points_world` in [−1, 1] (module docs), with truncation `tau` in world units and
/// the opacity below which a pixel counts as background.
pub fn fuse_tsdf(
    points_world: &[[f64; 3]],
    views: &[DepthView<'_>],
    tau: f64,
    min_alpha: f64,
) -> (Vec<f64>, TsdfStats) {
    let mut stats = TsdfStats::default();
    let sdf = points_world
        .iter()
        .map(|p| {
            let (mut sum, mut said, mut hidden) = (0.0, 0usize, 0usize);
            for view in views {
                match view_says(view, p, tau, min_alpha) {
                    Some(Seen::Value(v)) => {
                        sum += v;
                        said += 1;
                    }
                    Some(Seen::Hidden) => hidden += 1,
                    None => {}
                }
            }
            if said > 0 {
                stats.observed += 1;
                sum / said as f64
            } else if hidden > 0 {
                stats.hidden += 1;
                -1.0
            } else {
                stats.unseen += 1;
                1.0
            }
        })
        .collect();
    (sdf, stats)
}

enum Seen {
    Value(f64),
    Hidden,
}

/// What one view says of a point (module docs); `None` outside its image or behind it.
fn view_says(view: &DepthView<'_>, p: &[f64; 3], tau: f64, min_alpha: f64) -> Option<Seen> {
    let x = view.cam_from_world * Point3::new(p[0], p[1], p[2]);
    if x.z <= 0.0 {
        return None;
    }
    let c = &view.camera;
    let u = c.fx * x.x / x.z + c.cx;
    let v = c.fy * x.y / x.z + c.cy;
    if !(u >= 0.0 && v >= 0.0 && u < c.width as f64 && v < c.height as f64) {
        return None;
    }
    let pixel = v as usize * c.width + u as usize;
    let (depth, alpha) = (*view.depth.get(pixel)?, *view.alpha.get(pixel)?);
    if alpha < min_alpha || depth <= 0.0 {
        return Some(Seen::Value(1.0));
    }
    let d = (depth - x.z) / tau;
    if d < -1.0 {
        Some(Seen::Hidden)
    } else {
        Some(Seen::Value(d.min(1.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A camera at the origin looking down +z at the plane z = 2 (every pixel depth 2), with
    /// the right quarter of the image empty (alpha 0).
    fn plane_view(depth: &mut Vec<f64>, alpha: &mut Vec<f64>) -> (Isometry3<f64>, Pinhole) {
        let camera = Pinhole {
            fx: 50.0,
            fy: 50.0,
            cx: 32.0,
            cy: 32.0,
            width: 64,
            height: 64,
        };
        *depth = vec![2.0; 64 * 64];
        *alpha = (0..64 * 64)
            .map(|i| if i % 64 >= 48 { 0.0 } else { 1.0 })
            .collect();
        (Isometry3::identity(), camera)
    }

    #[test]
    fn signs_and_truncation_follow_the_depth_map() {
        let (mut depth, mut alpha) = (Vec::new(), Vec::new());
        let (pose, camera) = plane_view(&mut depth, &mut alpha);
        let view = DepthView {
            cam_from_world: pose,
            camera,
            depth: &depth,
            alpha: &alpha,
        };
        let points = [
            [0.0, 0.0, 1.95], // in front, within τ = 0.1: +0.5
            [0.0, 0.0, 2.05], // behind, within τ: −0.5
            [0.0, 0.0, 1.0],  // far in front: +1
            [0.0, 0.0, 3.0],  // far behind: hidden → −1
            [0.9, 0.0, 2.5],  // projects onto the empty quarter (u = 50): free
            [0.0, 0.0, -1.0], // behind the camera: unseen → +1
        ];
        let (sdf, stats) = fuse_tsdf(&points, &[view], 0.1, 0.5);
        let want = [0.5, -0.5, 1.0, -1.0, 1.0, 1.0];
        for (got, want) in sdf.iter().zip(want) {
            assert!((got - want).abs() < 1e-9, "{sdf:?}");
        }
        assert_eq!(
            stats,
            TsdfStats {
                observed: 4,
                hidden: 1,
                unseen: 1
            }
        );
    }

    #[test]
    fn views_average_and_a_moved_camera_sees_the_same_plane() {
        let (mut depth, mut alpha) = (Vec::new(), Vec::new());
        let (pose, camera) = plane_view(&mut depth, &mut alpha);
        // The same camera 0.5 back along −z sees the plane at depth 2.5: shift its map.
        let back: Vec<f64> = depth.iter().map(|d| d + 0.5).collect();
        let moved =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
        let views = [
            DepthView {
                cam_from_world: pose,
                camera,
                depth: &depth,
                alpha: &alpha,
            },
            DepthView {
                cam_from_world: moved,
                camera,
                depth: &back,
                alpha: &alpha,
            },
        ];
        let (sdf, _) = fuse_tsdf(&[[0.0, 0.0, 1.98]], &views, 0.1, 0.5);
        assert!((sdf[0] - 0.2).abs() < 1e-9, "{sdf:?}");
    }
}
