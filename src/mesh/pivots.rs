//! The 9 pivots of a Gaussian (SPEC §5, MILo): its centre and the 8 corners of the 3σ box,
//! p = μ + R·(b ⊙ 3s), b ∈ {−1, 1}³, with the vector–Jacobian product back to μ, log s and q.
//!
//! The scale passed here is the one the pivots use: callers apply the 3D filter and the subset
//! correction s̃ / (n_sub/N)^(1/3) (SPEC §5) to the log-scales before calling.

use nalgebra::Matrix3;

use crate::geometry::quaternion::{
    normalize_quat, normalize_quat_vjp, quat_to_rotation, quat_to_rotation_vjp,
};

/// Number of pivots per Gaussian.
pub const PIVOTS_PER_GAUSSIAN: usize = 9;

/// Box half-extent in standard deviations (SPEC §5: 3s).
const SIGMA_EXTENT: f64 = 3.0;

/// Gradients of a loss with respect to one Gaussian's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PivotGrads {
    /// dL/dμ.
    pub d_mean: [f64; 3],
    /// dL/d(log s).
    pub d_log_scale: [f64; 3],
    /// dL/dq for the unnormalized quaternion (w, x, y, z), through the normalization.
    pub d_quat: [f64; 4],
}

/// Offset to add to every log-scale when pivots come from `n_subset` of `n_total` Gaussians
/// (SPEC §5: s̃ / (n_sub/N)^(1/3)), i.e. −ln(n_sub/N)/3; 0 when the subset is everything or
/// the counts are unusable (zero).
pub fn subset_log_scale_offset(n_subset: usize, n_total: usize) -> f64 {
    if n_subset == 0 || n_total == 0 || n_subset >= n_total {
        return 0.0;
    }
    -((n_subset as f64) / (n_total as f64)).ln() / 3.0
}

/// The sign pattern b of corner `k` (0..8): bit 0 → x, bit 1 → y, bit 2 → z; set bit = +1.
pub fn corner_signs(k: usize) -> [f64; 3] {
    [0, 1, 2].map(|a| if (k >> a) & 1 == 1 { 1.0 } else { -1.0 })
}

/// The 9 pivots of a Gaussian: index 0 is the centre μ, index 1 + k the corner with
/// [`corner_signs`]`(k)`. The quaternion (w, x, y, z) is normalized here; a zero quaternion
/// gives non-finite pivots (callers keep quaternions away from zero, as 3DGS does).
pub fn gaussian_pivots(mean: [f64; 3], log_scale: [f64; 3], quat: [f64; 4]) -> [[f64; 3]; 9] {
    let r = quat_to_rotation(&normalize_quat(quat));
    let s = log_scale.map(f64::exp);
    let mut out = [mean; 9];
    for k in 0..8 {
        let b = corner_signs(k);
        let d = [0, 1, 2].map(|a| b[a] * SIGMA_EXTENT * s[a]);
        for i in 0..3 {
            out[1 + k][i] += r[(i, 0)] * d[0] + r[(i, 1)] * d[1] + r[(i, 2)] * d[2];
        }
    }
    out
}

/// Vector–Jacobian product of [`gaussian_pivots`]: given dL/dpivots (same layout), returns
/// dL/dμ, dL/d(log s) and dL/dq (unnormalized q).
pub fn gaussian_pivots_vjp(
    mean: [f64; 3],
    log_scale: [f64; 3],
    quat: [f64; 4],
    d_pivots: &[[f64; 3]; 9],
) -> PivotGrads {
    let _ = mean; // pivots are affine in μ with unit Jacobian
    let q_unit = normalize_quat(quat);
    let r = quat_to_rotation(&q_unit);
    let s = log_scale.map(f64::exp);
    let mut g = PivotGrads::default();
    // dL/dR = Σ_k g_k d_kᵀ, with d_k = b_k ⊙ 3s.
    let mut d_r = Matrix3::zeros();
    for (k, gp) in d_pivots.iter().enumerate() {
        for (dm, gc) in g.d_mean.iter_mut().zip(gp) {
            *dm += gc;
        }
        if k == 0 {
            continue;
        }
        let b = corner_signs(k - 1);
        let d = [0, 1, 2].map(|a| b[a] * SIGMA_EXTENT * s[a]);
        for i in 0..3 {
            for j in 0..3 {
                d_r[(i, j)] += gp[i] * d[j];
            }
        }
        // dp/ds_a = R[:, a] · 3 b_a, and ds_a/dlog s_a = s_a.
        for a in 0..3 {
            let col_dot = (0..3).map(|i| gp[i] * r[(i, a)]).sum::<f64>();
            g.d_log_scale[a] += col_dot * SIGMA_EXTENT * b[a] * s[a];
        }
    }
    g.d_quat = normalize_quat_vjp(quat, quat_to_rotation_vjp(&q_unit, &d_r));
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_rotation_gives_axis_aligned_box() {
        let p = gaussian_pivots(
            [1.0, 2.0, 3.0],
            [0.0, (2.0f64).ln(), (0.5f64).ln()],
            [2.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(p[0], [1.0, 2.0, 3.0]);
        // corner 0: b = (−1, −1, −1); corner 7: b = (1, 1, 1)
        for (a, b) in p[1].iter().zip([1.0 - 3.0, 2.0 - 6.0, 3.0 - 1.5]) {
            assert!((a - b).abs() < 1e-12);
        }
        for (a, b) in p[8].iter().zip([4.0, 8.0, 4.5]) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn subset_offset_scales_by_cube_root() {
        let off = subset_log_scale_offset(125, 1000);
        assert!((off.exp() - 2.0).abs() < 1e-12, "(1/8)^(-1/3) = 2");
        assert_eq!(subset_log_scale_offset(1000, 1000), 0.0);
        assert_eq!(subset_log_scale_offset(0, 1000), 0.0);
    }
}
