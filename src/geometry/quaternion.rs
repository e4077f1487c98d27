//! Unit quaternions `[w, x, y, z]` (Hamilton convention, as COLMAP and 3DGS store them) as plain
//! arrays, with the vector–Jacobian products that differentiable code needs: Gaussians store
//! unnormalized quaternions and normalize where used, so gradients pass through both steps.

use nalgebra::Matrix3;

/// `q / |q|` for `q = [w, x, y, z]`; a zero quaternion gives NaNs (and is culled by the renderer).
pub fn normalize_quat(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Rotation matrix of a unit quaternion `[w, x, y, z]` (Hamilton convention, as 3DGS and COLMAP).
pub fn quat_to_rotation(q: &[f64; 4]) -> Matrix3<f64> {
    let [w, x, y, z] = *q;
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Pulls a gradient on the entries of `quat_to_rotation(q)` back to the unit quaternion `q`.
pub fn quat_to_rotation_vjp(q: &[f64; 4], g: &Matrix3<f64>) -> [f64; 4] {
    let [w, x, y, z] = *q;
    let gw = 2.0
        * (-z * g[(0, 1)] + y * g[(0, 2)] + z * g[(1, 0)] - x * g[(1, 2)] - y * g[(2, 0)]
            + x * g[(2, 1)]);
    let gx = 2.0
        * (y * g[(0, 1)] + z * g[(0, 2)] + y * g[(1, 0)] - 2.0 * x * g[(1, 1)] - w * g[(1, 2)]
            + z * g[(2, 0)]
            + w * g[(2, 1)]
            - 2.0 * x * g[(2, 2)]);
    let gy = 2.0
        * (-2.0 * y * g[(0, 0)] + x * g[(0, 1)] + w * g[(0, 2)] + x * g[(1, 0)] + z * g[(1, 2)]
            - w * g[(2, 0)]
            + z * g[(2, 1)]
            - 2.0 * y * g[(2, 2)]);
    let gz = 2.0
        * (-2.0 * z * g[(0, 0)] - w * g[(0, 1)] + x * g[(0, 2)] + w * g[(1, 0)]
            - 2.0 * z * g[(1, 1)]
            + y * g[(1, 2)]
            + x * g[(2, 0)]
            + y * g[(2, 1)]);
    [gw, gx, gy, gz]
}

/// Pulls a gradient on `q / |q|` back to the stored (unnormalized) `q`.
pub fn normalize_quat_vjp(q: [f64; 4], g_unit: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let u = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    let dot: f64 = (0..4).map(|k| u[k] * g_unit[k]).sum();
    [0, 1, 2, 3].map(|k| (g_unit[k] - u[k] * dot) / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_matches_nalgebra_and_is_orthonormal() {
        let q = normalize_quat([0.9, 0.2, -0.3, 0.4]);
        let r = quat_to_rotation(&q);
        let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[0], q[1], q[2], q[3],
        ));
        assert!((r - uq.to_rotation_matrix().into_inner()).norm() < 1e-14);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
    }

    #[test]
    fn quaternion_vjps_match_finite_differences() {
        let q = [0.9, 0.2, -0.3, 0.4];
        let g = Matrix3::new(0.3, -1.0, 0.5, 0.2, 0.7, -0.4, 1.1, 0.05, -0.6);
        let f = |q: [f64; 4]| quat_to_rotation(&normalize_quat(q)).component_mul(&g).sum();
        let analytic = normalize_quat_vjp(q, quat_to_rotation_vjp(&normalize_quat(q), &g));
        for k in 0..4 {
            let (mut qp, mut qm) = (q, q);
            qp[k] += 1e-6;
            qm[k] -= 1e-6;
            let fd = (f(qp) - f(qm)) / 2e-6;
            assert!(
                (fd - analytic[k]).abs() < 1e-8,
                "{k}: {fd} vs {}",
                analytic[k]
            );
        }
    }
}
