//! Linear (DLT) triangulation from normalized image points and camera poses, and the checks a
//! triangulated point must pass (in front of its cameras, enough parallax).

use nalgebra::{Isometry3, Matrix3x4, Matrix4, Point3, Vector2, Vector4};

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
    let mut normal = Matrix4::<f64>::zeros();
    for (pose, x) in cams_from_world.iter().zip(points) {
        let p = projection(pose);
        for row in [x.x * p.row(2) - p.row(0), x.y * p.row(2) - p.row(1)] {
            normal += row.transpose() * row;
        }
    }
    let h = smallest_eigenvector(&normal)?;
    if h[3].abs() <= 1e-12 * h.norm() {
        return None;
    }
    let point = Point3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    point.coords.iter().all(|v| v.is_finite()).then_some(point)
}

/// Unit eigenvector of the smallest eigenvalue of the symmetric positive semi-definite `normal`.
/// Inverse iteration started from the inhomogeneous least-squares point (w = 1) converges in a
/// couple of steps for a finite point, where the smallest eigenvalue is far below the others; the
/// full symmetric eigen decomposition (several times slower, and the hot spot of the cheirality
/// tests in relative-pose estimation) runs only when the eigen residual says it has not.
fn smallest_eigenvector(normal: &Matrix4<f64>) -> Option<Vector4<f64>> {
    let scale = normal.trace();
    if let Some(h) = inverse_iteration(normal) {
        let lambda = h.dot(&(normal * h));
        if (normal * h - h * lambda).norm() <= 1e-13 * scale {
            return Some(h);
        }
    }
    let eigen = normal.symmetric_eigen();
    let smallest = (0..4).min_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]))?;
    Some(eigen.eigenvectors.column(smallest).into_owned())
}

/// Two steps of inverse iteration from the w = 1 least-squares solution; `None` when a solve
/// fails (a singular block: an exact point, or a degenerate configuration).
fn inverse_iteration(normal: &Matrix4<f64>) -> Option<Vector4<f64>> {
    let block = normal.fixed_view::<3, 3>(0, 0).into_owned();
    let point = block
        .lu()
        .solve(&(-normal.fixed_view::<3, 1>(0, 3).into_owned()))?;
    let mut h = Vector4::new(point.x, point.y, point.z, 1.0).normalize();
    let lu = normal.lu();
    for _ in 0..2 {
        let next = lu.solve(&h)?;
        let norm = next.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return None;
        }
        h = next / norm;
    }
    Some(h)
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

    #[test]
    fn inverse_iteration_matches_the_symmetric_eigen_decomposition() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut fast_path = 0;
        for trial in 0..500 {
            let cam2_from_cam1 = Isometry3::from_parts(
                Translation3::from(Vector3::new(-1.0, rng.gen_range(-0.2..0.2), 0.1)),
                UnitQuaternion::from_euler_angles(0.0, rng.gen_range(-0.2..0.2), 0.0),
            );
            // Near and far points (the far ones have little parallax), some behind camera 1.
            let depth = if trial % 5 == 0 {
                1e4
            } else {
                rng.gen_range(-3.0..30.0)
            };
            let point = Point3::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0), depth);
            let mut noise = || Vector2::new(rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3));
            let p2 = cam2_from_cam1 * point;
            let (n1, n2) = (noise(), noise());
            let x1 = Vector2::new(point.x / point.z, point.y / point.z) + n1;
            let x2 = Vector2::new(p2.x / p2.z, p2.y / p2.z) + n2;
            let mut normal = Matrix4::<f64>::zeros();
            for (pose, x) in [(Isometry3::identity(), x1), (cam2_from_cam1, x2)] {
                let p = projection(&pose);
                for row in [x.x * p.row(2) - p.row(0), x.y * p.row(2) - p.row(1)] {
                    normal += row.transpose() * row;
                }
            }
            let eigen = normal.symmetric_eigen();
            let k = (0..4)
                .min_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]))
                .unwrap();
            let reference = eigen.eigenvectors.column(k).into_owned();
            let h = smallest_eigenvector(&normal).unwrap();
            let difference = (h - reference).norm().min((h + reference).norm());
            assert!(difference < 1e-9, "trial {trial}: {difference}");
            fast_path += usize::from(inverse_iteration(&normal).is_some_and(|g| {
                let lambda = g.dot(&(normal * g));
                (normal * g - g * lambda).norm() <= 1e-13 * normal.trace()
            }));
        }
        assert!(
            fast_path > 400,
            "inverse iteration accepted {fast_path} of 500"
        );
    }
}
