//! The 9 pivots of a Gaussian (SPEC §5, MILo): its centre and the 8 corners of the 3σ box,
//! p = μ + R·(b ⊙ 3s), b ∈ {−1, 1}³, with the vector–Jacobian product back to μ, log s and q.
//!
//! The scale passed here is the one the pivots use: callers apply the 3D filter and the subset
//! correction s̃ / (n_sub/N)^(1/3) (SPEC §5) to the log-scales before calling.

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

/// Rotation matrix (row-major) of a unit quaternion (w, x, y, z).
fn rotation(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Derivatives dR/dq_c (c = w, x, y, z) of [`rotation`] at the unit quaternion q.
fn rotation_derivatives(q: [f64; 4]) -> [[[f64; 3]; 3]; 4] {
    let [w, x, y, z] = q.map(|c| 2.0 * c);
    [
        [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]],
        [[0.0, y, z], [y, -2.0 * x, -w], [z, w, -2.0 * x]],
        [[-2.0 * y, x, w], [x, 0.0, z], [-w, z, -2.0 * y]],
        [[-2.0 * z, -w, x], [w, -2.0 * z, y], [x, y, 0.0]],
    ]
}

fn normalized(quat: [f64; 4]) -> ([f64; 4], f64) {
    let n = quat.iter().map(|c| c * c).sum::<f64>().sqrt();
    (quat.map(|c| c / n), n)
}

/// The 9 pivots of a Gaussian: index 0 is the centre μ, index 1 + k the corner with
/// [`corner_signs`]`(k)`. The quaternion (w, x, y, z) is normalized here; a zero quaternion
/// gives non-finite pivots (callers keep quaternions away from zero, as 3DGS does).
pub fn gaussian_pivots(mean: [f64; 3], log_scale: [f64; 3], quat: [f64; 4]) -> [[f64; 3]; 9] {
    let (q, _) = normalized(quat);
    let r = rotation(q);
    let s = log_scale.map(f64::exp);
    let mut out = [mean; 9];
    for k in 0..8 {
        let b = corner_signs(k);
        let d = [0, 1, 2].map(|a| b[a] * SIGMA_EXTENT * s[a]);
        for i in 0..3 {
            out[1 + k][i] += r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2];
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
    let (q, qn) = normalized(quat);
    let r = rotation(q);
    let s = log_scale.map(f64::exp);
    let mut g = PivotGrads::default();
    // dL/dR = Σ_k g_k d_kᵀ, with d_k = b_k ⊙ 3s.
    let mut d_r = [[0.0; 3]; 3];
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
                d_r[i][j] += gp[i] * d[j];
            }
        }
        // dp/ds_a = R[:, a] · 3 b_a, and ds_a/dlog s_a = s_a.
        for a in 0..3 {
            let col_dot = (0..3).map(|i| gp[i] * r[i][a]).sum::<f64>();
            g.d_log_scale[a] += col_dot * SIGMA_EXTENT * b[a] * s[a];
        }
    }
    let dr_dq = rotation_derivatives(q);
    let mut d_qhat = [0.0; 4];
    for c in 0..4 {
        d_qhat[c] = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| d_r[i][j] * dr_dq[c][i][j])
            .sum();
    }
    // q̂ = q/|q|: dL/dq = (I − q̂ q̂ᵀ) dL/dq̂ / |q|.
    let proj = (0..4).map(|c| q[c] * d_qhat[c]).sum::<f64>();
    for c in 0..4 {
        g.d_quat[c] = (d_qhat[c] - q[c] * proj) / qn;
    }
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

    #[test]
    fn rotation_is_orthonormal() {
        let (q, _) = normalized([0.3, -0.5, 0.7, 0.2]);
        let r = rotation(q);
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
