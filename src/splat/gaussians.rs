//! The Gaussian scene: one struct of parallel arrays, f64, in the parameterization that training
//! optimizes (log-scales, opacity logits, unnormalized quaternions), as 3DGS stores it.

use nalgebra::{Matrix3, Vector3};

use super::sh::{num_coeffs, SH_COEFFS_MAX, SH_DEGREE_MAX};
pub use crate::geometry::quaternion::{
    normalize_quat, normalize_quat_vjp, quat_to_rotation, quat_to_rotation_vjp,
};

/// A scene of `len()` Gaussians. All vectors have the same length (see [`Gaussians::check`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Gaussians {
    /// Centres in world coordinates.
    pub means: Vec<Vector3<f64>>,
    /// Natural log of the three standard deviations along the Gaussian's local axes.
    pub log_scales: Vec<Vector3<f64>>,
    /// Rotation local → world as a quaternion `[w, x, y, z]`, stored unnormalized and normalized
    /// where used (as 3DGS does); a zero or non-finite quaternion culls the Gaussian.
    pub quats: Vec<[f64; 4]>,
    /// Opacity before the sigmoid.
    pub opacity_logits: Vec<f64>,
    /// SH coefficients `sh[i][k][channel]`, `k < 16`; only `k < (sh_degree+1)²` are used, the
    /// rest are kept zero by the readers.
    pub sh: Vec<[[f64; 3]; SH_COEFFS_MAX]>,
    /// SH degree of the scene, 0..=3.
    pub sh_degree: usize,
}

/// A scene whose arrays disagree or whose SH degree is out of range.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GaussiansError {
    #[error("Gaussian arrays disagree in length: {field} has {got}, means has {expected}")]
    LengthMismatch {
        field: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("SH degree {0} is out of range (0..=3)")]
    ShDegree(usize),
}

impl Gaussians {
    /// An empty scene of the given SH degree (clamped to 3).
    pub fn empty(sh_degree: usize) -> Self {
        Self {
            means: Vec::new(),
            log_scales: Vec::new(),
            quats: Vec::new(),
            opacity_logits: Vec::new(),
            sh: Vec::new(),
            sh_degree: sh_degree.min(SH_DEGREE_MAX),
        }
    }

    /// Number of Gaussians.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// True when the scene holds no Gaussian.
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// SH coefficients per channel in use, `(sh_degree+1)²`.
    pub fn num_sh_coeffs(&self) -> usize {
        num_coeffs(self.sh_degree)
    }

    /// Appends one Gaussian with the given parameters.
    pub fn push(
        &mut self,
        mean: Vector3<f64>,
        log_scale: Vector3<f64>,
        quat_wxyz: [f64; 4],
        opacity_logit: f64,
        sh: [[f64; 3]; SH_COEFFS_MAX],
    ) {
        self.means.push(mean);
        self.log_scales.push(log_scale);
        self.quats.push(quat_wxyz);
        self.opacity_logits.push(opacity_logit);
        self.sh.push(sh);
    }

    /// Checks that every array has `len()` entries and that the SH degree is in range.
    pub fn check(&self) -> Result<(), GaussiansError> {
        if self.sh_degree > SH_DEGREE_MAX {
            return Err(GaussiansError::ShDegree(self.sh_degree));
        }
        let expected = self.means.len();
        let lengths = [
            ("log_scales", self.log_scales.len()),
            ("quats", self.quats.len()),
            ("opacity_logits", self.opacity_logits.len()),
            ("sh", self.sh.len()),
        ];
        for (field, got) in lengths {
            if got != expected {
                return Err(GaussiansError::LengthMismatch {
                    field,
                    got,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// Opacity of Gaussian `i`, `sigmoid(logit)`.
    pub fn opacity(&self, i: usize) -> f64 {
        sigmoid(self.opacity_logits[i])
    }

    /// Rotation local → world of Gaussian `i` (its normalized quaternion).
    pub fn rotation(&self, i: usize) -> Matrix3<f64> {
        quat_to_rotation(&normalize_quat(self.quats[i]))
    }

    /// World-frame covariance `R S Sᵀ Rᵀ` of Gaussian `i`.
    pub fn covariance(&self, i: usize) -> Matrix3<f64> {
        let r = self.rotation(i);
        let s = self.log_scales[i].map(f64::exp);
        let rs = r * Matrix3::from_diagonal(&s);
        rs * rs.transpose()
    }
}

/// `1 / (1 + exp(−x))`.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `log(p / (1 − p))`, the inverse of [`sigmoid`].
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_reports_the_short_array() {
        let mut g = Gaussians::empty(0);
        g.push(
            Vector3::zeros(),
            Vector3::zeros(),
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            [[0.0; 3]; 16],
        );
        assert_eq!(g.check(), Ok(()));
        g.opacity_logits.clear();
        assert_eq!(
            g.check(),
            Err(GaussiansError::LengthMismatch {
                field: "opacity_logits",
                got: 0,
                expected: 1
            })
        );
        assert!((sigmoid(logit(0.3)) - 0.3).abs() < 1e-15);
    }
}
