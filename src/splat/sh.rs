//! Real spherical harmonics up to degree 3, in the basis and sign convention of 3DGS and gsplat
//! (`sh_utils.py` / `spherical_harmonics.cu`), so that coefficients read from a 3DGS PLY give the
//! same colours here as in those programs.
//!
//! Coefficient `k` of degree `l` has index `l² ..< (l+1)²`; a degree-`d` scene uses `(d+1)²` of the
//! 16 coefficients per channel.

use nalgebra::Vector3;

/// Number of SH coefficients per channel at degree 3.
pub const SH_COEFFS_MAX: usize = 16;
/// Highest supported SH degree.
pub const SH_DEGREE_MAX: usize = 3;
/// Degree-0 constant `1 / (2 sqrt(pi))`.
pub const SH_C0: f64 = 0.282_094_791_773_878_14;
const SH_C1: f64 = 0.488_602_511_902_919_9;
const SH_C2: [f64; 5] = [
    1.092_548_430_592_079_2,
    -1.092_548_430_592_079_2,
    0.315_391_565_252_520_05,
    -1.092_548_430_592_079_2,
    0.546_274_215_296_039_6,
];
const SH_C3: [f64; 7] = [
    -0.590_043_589_926_643_5,
    2.890_611_442_640_554,
    -0.457_045_799_464_465_8,
    0.373_176_332_590_115_4,
    -0.457_045_799_464_465_8,
    1.445_305_721_320_277,
    -0.590_043_589_926_643_5,
];

/// Coefficients per channel used at `degree` (`(degree+1)²`).
pub fn num_coeffs(degree: usize) -> usize {
    (degree + 1) * (degree + 1)
}

/// The 16 basis values at the unit direction `d`; entries past `num_coeffs(degree)` are zero.
pub fn basis(degree: usize, d: &Vector3<f64>) -> [f64; SH_COEFFS_MAX] {
    let (x, y, z) = (d.x, d.y, d.z);
    let mut b = [0.0; SH_COEFFS_MAX];
    b[0] = SH_C0;
    if degree >= 1 {
        b[1] = -SH_C1 * y;
        b[2] = SH_C1 * z;
        b[3] = -SH_C1 * x;
    }
    if degree >= 2 {
        let (xx, yy, zz) = (x * x, y * y, z * z);
        b[4] = SH_C2[0] * x * y;
        b[5] = SH_C2[1] * y * z;
        b[6] = SH_C2[2] * (2.0 * zz - xx - yy);
        b[7] = SH_C2[3] * x * z;
        b[8] = SH_C2[4] * (xx - yy);
        if degree >= 3 {
            b[9] = SH_C3[0] * y * (3.0 * xx - yy);
            b[10] = SH_C3[1] * x * y * z;
            b[11] = SH_C3[2] * y * (4.0 * zz - xx - yy);
            b[12] = SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
            b[13] = SH_C3[4] * x * (4.0 * zz - xx - yy);
            b[14] = SH_C3[5] * z * (xx - yy);
            b[15] = SH_C3[6] * x * (xx - 3.0 * yy);
        }
    }
    b
}

/// Gradient of each basis polynomial with respect to the (not yet normalized) direction
/// components, evaluated at `d`. The caller chains through the normalization.
pub fn basis_gradient(degree: usize, d: &Vector3<f64>) -> [Vector3<f64>; SH_COEFFS_MAX] {
    let (x, y, z) = (d.x, d.y, d.z);
    let mut g = [Vector3::zeros(); SH_COEFFS_MAX];
    if degree >= 1 {
        g[1] = Vector3::new(0.0, -SH_C1, 0.0);
        g[2] = Vector3::new(0.0, 0.0, SH_C1);
        g[3] = Vector3::new(-SH_C1, 0.0, 0.0);
    }
    if degree >= 2 {
        g[4] = SH_C2[0] * Vector3::new(y, x, 0.0);
        g[5] = SH_C2[1] * Vector3::new(0.0, z, y);
        g[6] = SH_C2[2] * Vector3::new(-2.0 * x, -2.0 * y, 4.0 * z);
        g[7] = SH_C2[3] * Vector3::new(z, 0.0, x);
        g[8] = SH_C2[4] * Vector3::new(2.0 * x, -2.0 * y, 0.0);
        if degree >= 3 {
            let (xx, yy, zz) = (x * x, y * y, z * z);
            g[9] = SH_C3[0] * Vector3::new(6.0 * x * y, 3.0 * xx - 3.0 * yy, 0.0);
            g[10] = SH_C3[1] * Vector3::new(y * z, x * z, x * y);
            g[11] = SH_C3[2] * Vector3::new(-2.0 * x * y, 4.0 * zz - xx - 3.0 * yy, 8.0 * y * z);
            g[12] =
                SH_C3[3] * Vector3::new(-6.0 * x * z, -6.0 * y * z, 6.0 * zz - 3.0 * xx - 3.0 * yy);
            g[13] = SH_C3[4] * Vector3::new(4.0 * zz - 3.0 * xx - yy, -2.0 * x * y, 8.0 * x * z);
            g[14] = SH_C3[5] * Vector3::new(2.0 * x * z, -2.0 * y * z, xx - yy);
            g[15] = SH_C3[6] * Vector3::new(3.0 * xx - 3.0 * yy, -6.0 * x * y, 0.0);
        }
    }
    g
}

/// The DC coefficient that renders as `rgb` (in [0, 1]) from every direction: `(rgb − 0.5) / C0`.
pub fn rgb_to_dc(rgb: f64) -> f64 {
    (rgb - 0.5) / SH_C0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic gradient of every basis polynomial matches central differences.
    #[test]
    fn basis_gradient_matches_finite_differences() {
        let d = Vector3::new(0.3, -0.5, 0.8);
        let g = basis_gradient(3, &d);
        let h = 1e-6;
        for axis in 0..3 {
            let mut dp = d;
            let mut dm = d;
            dp[axis] += h;
            dm[axis] -= h;
            let (bp, bm) = (basis(3, &dp), basis(3, &dm));
            for k in 0..SH_COEFFS_MAX {
                let fd = (bp[k] - bm[k]) / (2.0 * h);
                assert!(
                    (fd - g[k][axis]).abs() < 1e-8,
                    "k {k} axis {axis}: {fd} vs {}",
                    g[k][axis]
                );
            }
        }
    }

    /// The 16 basis functions are orthonormal over the sphere (checks every constant
    /// independently of how the polynomials were written): a Fibonacci-sphere quadrature.
    #[test]
    fn basis_is_orthonormal() {
        let n = 40_000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let mut gram = [[0.0; SH_COEFFS_MAX]; SH_COEFFS_MAX];
        for s in 0..n {
            let z = 1.0 - (2.0 * s as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * s as f64;
            let b = basis(3, &Vector3::new(r * phi.cos(), r * phi.sin(), z));
            for i in 0..SH_COEFFS_MAX {
                for j in 0..SH_COEFFS_MAX {
                    gram[i][j] += b[i] * b[j] * 4.0 * std::f64::consts::PI / n as f64;
                }
            }
        }
        for (i, row) in gram.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!((v - expected).abs() < 1e-3, "<Y{i}, Y{j}> = {v}");
            }
        }
    }

    /// Degree 1 at +z: only the z-term is non-zero; higher entries stay zero below degree 3.
    #[test]
    fn basis_values_and_degree_masking() {
        let b = basis(1, &Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(b[0], SH_C0);
        assert_eq!(b[2], SH_C1);
        assert_eq!(b[1], 0.0);
        assert!(b[4..].iter().all(|&v| v == 0.0));
        assert!((SH_C0 * rgb_to_dc(0.75) + 0.5 - 0.75).abs() < 1e-15);
    }
}
