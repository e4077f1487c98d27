//! Linear (DLT) triangulation from normalized image points and camera poses, and the checks a
//! triangulated point must pass (in front of its cameras, enough parallax).

use nalgebra::{Isometry3, Matrix3x4, OMatrix, Point3, Vector2, U4};

/// The 3×4 projection matrix `[R | t]` of a normalized camera.
fn projection(cam_from_world: &Isometry3<f64>) -> Matrix3x4<f64> {
    cam_from_world
        .to_homogeneous()
        .fixed_view::<3, 4>(0, 0)
        .into_owned()
}

/// DLT triangulation of one point seen at normalized coordinates `points[k]` by the cameras
/// `cams_from_world[k]`. `None` with fewer than two views or when the point lies at infinity.
pub fn triangulate(
    cams_from_world: &[Isometry3<f64>],
    points: &[Vector2<f64>],
) -> Option<Point3<f64>> {
    let n = cams_from_world.len();
    if n < 2 || points.len() != n {
        return None;
    }
    // Rows x·P₃ − P₁ and y·P₃ − P₂ per view; the solution is the smallest right singular vector.
    // Accumulating AᵀA (4×4) keeps this allocation-light for long tracks.
    let mut normal = OMatrix::<f64, U4, U4>::zeros();
    for (pose, x) in cams_from_world.iter().zip(points) {
        let p = projection(pose);
        for row in [x.x * p.row(2) - p.row(0), x.y * p.row(2) - p.row(1)] {
            normal += row.transpose() * row;
        }
    }
    let eigen = normal.symmetric_eigen();
    let smallest = (0..4).min_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]))?;
    let h = eigen.eigenvectors.column(smallest);
    if h[3].abs() <= 1e-12 * h.norm() {
        return None;
    }
    let point = Point3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    point.coords.iter().all(|v| v.is_finite()).then_some(point)
}

/// Two-view triangulation with camera 1 at the origin: the point in camera 1's frame.
pub fn triangulate_two_view(
    cam2_from_cam1: &Isometry3<f64>,
    x1: &Vector2<f64>,
    x2: &Vector2<f64>,
) -> Option<Point3<f64>> {
    triangulate(&[Isometry3::identity(), *cam2_from_cam1], &[*x1, *x2])
}

/// The largest angle in degrees between the rays from any two camera centres to `point`.
pub fn max_triangulation_angle_deg(cams_from_world: &[Isometry3<f64>], point: &Point3<f64>) -> f64 {
    let rays: Vec<_> = cams_from_world
        .iter()
        .map(|pose| (point - pose.inverse_transform_point(&Point3::origin())).normalize())
        .collect();
    let mut best: f64 = 0.0;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            best = best.max(a.dot(b).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn recovers_an_exact_point_from_three_views() {
        let point = Point3::new(0.3, -0.4, 5.0);
        let poses: Vec<_> = (0..3)
            .map(|i| {
                Isometry3::from_parts(
                    Translation3::new(-(i as f64), 0.1 * i as f64, 0.0),
                    UnitQuaternion::from_euler_angles(0.0, 0.05 * i as f64, 0.0),
                )
            })
            .collect();
        let observations: Vec<_> = poses
            .iter()
            .map(|pose| {
                let p = pose * point;
                Vector2::new(p.x / p.z, p.y / p.z)
            })
            .collect();
        let estimate = triangulate(&poses, &observations).unwrap();
        assert!((estimate - point).norm() < 1e-9);
        assert!(max_triangulation_angle_deg(&poses, &point) > 10.0);
        assert!(triangulate(&poses[..1], &observations[..1]).is_none());
    }

    #[test]
    fn parallel_rays_give_no_point() {
        let poses = [
            Isometry3::identity(),
            Isometry3::from_parts(
                Translation3::from(Vector3::new(-1.0, 0.0, 0.0)),
                UnitQuaternion::identity(),
            ),
        ];
        let x = Vector2::new(0.1, 0.2);
        assert!(triangulate(&poses, &[x, x]).is_none());
    }
}
