//! The photometric loss of 3DGS / GloSplat and image metrics: the f64 CPU reference.
//!
//! `L = (1 − λ)·L1 + λ·(1 − SSIM)` (SPEC §4, λ = 0.2), with
//! - `L1 = mean |x − y|` over all pixels and the three channels;
//! - `SSIM = mean` of the SSIM map over all pixels and channels, the map computed as 3DGS's
//!   `ssim()` does: an 11×11 Gaussian window (σ = 1.5, normalized 1-D weights, 2-D = outer
//!   product), applied per channel as a same-size convolution with **zero padding** (torch
//!   `conv2d(padding = 5)`): near the border the window is not renormalized.
//!   `μ = w∗x`, `σx² = w∗x² − μx²`, `σxy = w∗(xy) − μxμy`,
//!   `ssim = (2μxμy + C1)(2σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2))`, C1 = 0.01², C2 = 0.03².
//!
//! The gradient is analytic. With `a = ∂ssim/∂μx` (total, through σx² and σxy too),
//! `b = ∂ssim/∂(w∗x²)`, `c = ∂ssim/∂(w∗xy)` per pixel, the chain rule through the three
//! convolutions gives `∂SSIM/∂x(q) = (1/M)·[(w⋆a)(q) + 2x(q)(w⋆b)(q) + y(q)(w⋆c)(q)]` where `⋆` is
//! the correlation with the same zero padding (equal to the convolution: the window is
//! symmetric) and `M` = pixels × 3. The L1 term uses the subgradient 0 where `x = y` (as torch's
//! `abs` does). The GPU kernels (`loss_gpu`) compute the same quantities with separable passes;
//! this reference applies the full 11×11 window directly, so the two are independent.

use super::TrainError;

/// Side of the SSIM window in pixels (3DGS `ssim(window_size = 11)`; SPEC §4).
pub const SSIM_WINDOW: usize = 11;
/// Half the window: taps reach `±SSIM_RADIUS` pixels (3DGS conv2d `padding = 5`).
pub const SSIM_RADIUS: usize = SSIM_WINDOW / 2;

/// Options of the photometric loss.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossOptions {
    /// Weight of the D-SSIM term, `λ` in `(1 − λ)·L1 + λ·(1 − SSIM)`; unitless. SPEC §4 (3DGS
    /// `lambda_dssim = 0.2`).
    pub lambda: f64,
    /// Standard deviation of the Gaussian window, pixels. SPEC §4 (3DGS `gaussian(11, 1.5)`).
    pub sigma: f64,
    /// SSIM stabilizer `C1 = (K1·L)²` with K1 = 0.01, L = 1 (images in [0, 1]); 3DGS `ssim`.
    pub c1: f64,
    /// SSIM stabilizer `C2 = (K2·L)²` with K2 = 0.03, L = 1; 3DGS `ssim`.
    pub c2: f64,
}

impl Default for LossOptions {
    fn default() -> Self {
        Self {
            lambda: 0.2,
            sigma: 1.5,
            c1: 0.01 * 0.01,
            c2: 0.03 * 0.03,
        }
    }
}

impl LossOptions {
    /// Defaults with another `λ`.
    pub fn with_lambda(lambda: f64) -> Self {
        Self {
            lambda,
            ..Self::default()
        }
    }

    pub(crate) fn validate(&self) -> Result<(), TrainError> {
        let ok = self.lambda.is_finite()
            && (0.0..=1.0).contains(&self.lambda)
            && self.sigma.is_finite()
            && self.sigma > 0.0
            && self.c1.is_finite()
            && self.c1 > 0.0
            && self.c2.is_finite()
            && self.c2 > 0.0;
        if ok {
            Ok(())
        } else {
            Err(TrainError::BadLossOptions(format!(
                "lambda {} must lie in [0, 1], sigma {}, c1 {} and c2 {} must be finite and > 0",
                self.lambda, self.sigma, self.c1, self.c2
            )))
        }
    }
}

/// The normalized 1-D Gaussian window: `exp(−(k − 5)²/(2σ²))` for k = 0..11, summing to 1
/// (3DGS `gaussian(window_size, sigma)`).
pub fn gaussian_window(sigma: f64) -> [f64; SSIM_WINDOW] {
    let mut weights = [0.0; SSIM_WINDOW];
    for (k, weight) in weights.iter_mut().enumerate() {
        let d = k as f64 - SSIM_RADIUS as f64;
        *weight = (-(d * d) / (2.0 * sigma * sigma)).exp();
    }
    let sum: f64 = weights.iter().sum();
    weights.map(|weight| weight / sum)
}

fn check_images(
    rendered_len: usize,
    target_len: usize,
    width: usize,
    height: usize,
) -> Result<(), TrainError> {
    let pixels = width
        .checked_mul(height)
        .ok_or(TrainError::EmptyImage { width, height })?;
    if pixels == 0 {
        return Err(TrainError::EmptyImage { width, height });
    }
    for (which, len) in [("rendered", rendered_len), ("target", target_len)] {
        if len != pixels {
            return Err(TrainError::ImageSize {
                which,
                len,
                width,
                height,
            });
        }
    }
    Ok(())
}

/// One channel plane (row-major) convolved with the 11×11 window `w ⊗ w`, same size, zero
/// padding: the full 2-D sum, no separation.
fn window_2d(plane: &[f64], width: usize, height: usize, w: &[f64; SSIM_WINDOW]) -> Vec<f64> {
    let r = SSIM_RADIUS as isize;
    let mut out = vec![0.0; plane.len()];
    for j in 0..height as isize {
        for i in 0..width as isize {
            let mut sum = 0.0;
            for dj in -r..=r {
                let jj = j + dj;
                if jj < 0 || jj >= height as isize {
                    continue;
                }
                for di in -r..=r {
                    let ii = i + di;
                    if ii < 0 || ii >= width as isize {
                        continue;
                    }
                    let weight = w[(dj + r) as usize] * w[(di + r) as usize];
                    sum += weight * plane[jj as usize * width + ii as usize];
                }
            }
            out[j as usize * width + i as usize] = sum;
        }
    }
    out
}

/// Per pixel and channel: the SSIM value and its partials `(a, b, c)` (module docs).
struct SsimPlane {
    ssim: Vec<f64>,
    d_mu_x: Vec<f64>,
    d_e_xx: Vec<f64>,
    d_e_xy: Vec<f64>,
}

fn ssim_plane(
    x: &[f64],
    y: &[f64],
    width: usize,
    height: usize,
    options: &LossOptions,
) -> SsimPlane {
    let w = gaussian_window(options.sigma);
    let conv = |plane: &[f64]| window_2d(plane, width, height, &w);
    let xx: Vec<f64> = x.iter().map(|v| v * v).collect();
    let yy: Vec<f64> = y.iter().map(|v| v * v).collect();
    let xy: Vec<f64> = x.iter().zip(y).map(|(a, b)| a * b).collect();
    let (mu_x, mu_y) = (conv(x), conv(y));
    let (e_xx, e_yy, e_xy) = (conv(&xx), conv(&yy), conv(&xy));
    let n = x.len();
    let mut plane = SsimPlane {
        ssim: vec![0.0; n],
        d_mu_x: vec![0.0; n],
        d_e_xx: vec![0.0; n],
        d_e_xy: vec![0.0; n],
    };
    let (c1, c2) = (options.c1, options.c2);
    for p in 0..n {
        let (mx, my) = (mu_x[p], mu_y[p]);
        let s_xx = e_xx[p] - mx * mx;
        let s_yy = e_yy[p] - my * my;
        let s_xy = e_xy[p] - mx * my;
        let n1 = 2.0 * mx * my + c1;
        let n2 = 2.0 * s_xy + c2;
        let d1 = mx * mx + my * my + c1;
        let d2 = s_xx + s_yy + c2;
        let ssim = n1 * n2 / (d1 * d2);
        // ∂/∂σx² = ∂/∂(w∗x²); ∂/∂σxy = ∂/∂(w∗xy); μx reaches n1, d1, σx² (−2μx) and σxy (−μy).
        let b = -ssim / d2;
        let c = 2.0 * n1 / (d1 * d2);
        let a = 2.0 * my * n2 / (d1 * d2) - 2.0 * mx * ssim / d1 - 2.0 * mx * b - my * c;
        plane.ssim[p] = ssim;
        plane.d_mu_x[p] = a;
        plane.d_e_xx[p] = b;
        plane.d_e_xy[p] = c;
    }
    plane
}

fn channel(image: &[[f64; 3]], c: usize) -> Vec<f64> {
    image.iter().map(|px| px[c]).collect()
}

/// The SSIM map (per pixel, per channel) of `rendered` against `target`, both row-major
/// `width × height`, pixel `j·width + i`.
pub fn ssim_map(
    rendered: &[[f64; 3]],
    target: &[[f64; 3]],
    width: usize,
    height: usize,
) -> Result<Vec<[f64; 3]>, TrainError> {
    check_images(rendered.len(), target.len(), width, height)?;
    let options = LossOptions::default();
    let mut map = vec![[0.0; 3]; rendered.len()];
    for c in 0..3 {
        let plane = ssim_plane(
            &channel(rendered, c),
            &channel(target, c),
            width,
            height,
            &options,
        );
        for (out, value) in map.iter_mut().zip(plane.ssim) {
            out[c] = value;
        }
    }
    Ok(map)
}

/// Mean SSIM over pixels and channels (3DGS's `ssim()`, the evaluation metric of SPEC §7).
pub fn ssim(
    rendered: &[[f64; 3]],
    target: &[[f64; 3]],
    width: usize,
    height: usize,
) -> Result<f64, TrainError> {
    let map = ssim_map(rendered, target, width, height)?;
    let sum: f64 = map.iter().flatten().sum();
    Ok(sum / (3 * map.len()) as f64)
}

/// PSNR in dB of images in [0, 1]: `−10·log10(MSE)`, MSE over pixels and channels (3DGS
/// `psnr`, SPEC §7). Identical images give `+∞`.
pub fn psnr(
    rendered: &[[f64; 3]],
    target: &[[f64; 3]],
    width: usize,
    height: usize,
) -> Result<f64, TrainError> {
    check_images(rendered.len(), target.len(), width, height)?;
    let sum: f64 = rendered
        .iter()
        .zip(target)
        .flat_map(|(x, y)| (0..3).map(move |c| (x[c] - y[c]) * (x[c] - y[c])))
        .sum();
    let mse = sum / (3 * rendered.len()) as f64;
    Ok(if mse == 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    })
}

/// `(L, ∂L/∂rendered)` with the default window and constants and the given `λ`.
pub fn photometric_loss(
    rendered: &[[f64; 3]],
    target: &[[f64; 3]],
    width: usize,
    height: usize,
    lambda: f64,
) -> Result<(f64, Vec<[f64; 3]>), TrainError> {
    photometric_loss_with_options(
        rendered,
        target,
        width,
        height,
        &LossOptions::with_lambda(lambda),
    )
}

/// `(L, ∂L/∂rendered)` for any [`LossOptions`].
pub fn photometric_loss_with_options(
    rendered: &[[f64; 3]],
    target: &[[f64; 3]],
    width: usize,
    height: usize,
    options: &LossOptions,
) -> Result<(f64, Vec<[f64; 3]>), TrainError> {
    check_images(rendered.len(), target.len(), width, height)?;
    options.validate()?;
    let lambda = options.lambda;
    let count = (3 * rendered.len()) as f64;
    let w = gaussian_window(options.sigma);
    let mut l1_sum = 0.0;
    let mut ssim_sum = 0.0;
    let mut grad = vec![[0.0; 3]; rendered.len()];
    for c in 0..3 {
        let x = channel(rendered, c);
        let y = channel(target, c);
        let plane = ssim_plane(&x, &y, width, height, options);
        ssim_sum += plane.ssim.iter().sum::<f64>();
        let conv = |p: &[f64]| window_2d(p, width, height, &w);
        let (wa, wb, wc) = (
            conv(&plane.d_mu_x),
            conv(&plane.d_e_xx),
            conv(&plane.d_e_xy),
        );
        for (p, grad_p) in grad.iter_mut().enumerate() {
            let diff = x[p] - y[p];
            l1_sum += diff.abs();
            let sign = if diff > 0.0 {
                1.0
            } else if diff < 0.0 {
                -1.0
            } else {
                0.0
            };
            let d_ssim = wa[p] + 2.0 * x[p] * wb[p] + y[p] * wc[p];
            grad_p[c] = ((1.0 - lambda) * sign - lambda * d_ssim) / count;
        }
    }
    let loss = (1.0 - lambda) * l1_sum / count + lambda * (1.0 - ssim_sum / count);
    Ok((loss, grad))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_normalized_and_symmetric() {
        let w = gaussian_window(1.5);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        for k in 0..SSIM_WINDOW {
            assert_eq!(w[k], w[SSIM_WINDOW - 1 - k]);
        }
        // exp(−25/4.5) relative to the centre tap.
        assert!((w[0] / w[5] - (-25.0f64 / 4.5).exp()).abs() < 1e-15);
    }

    #[test]
    fn bad_sizes_and_options_are_errors() {
        let img = vec![[0.5; 3]; 6];
        assert!(matches!(
            photometric_loss(&img, &img, 4, 2, 0.2),
            Err(TrainError::ImageSize {
                which: "rendered",
                ..
            })
        ));
        assert!(matches!(
            photometric_loss(&[], &[], 0, 3, 0.2),
            Err(TrainError::EmptyImage { .. })
        ));
        assert!(matches!(
            photometric_loss(&img, &img, 3, 2, 1.5),
            Err(TrainError::BadLossOptions(_))
        ));
    }
}
