//! Row kernels: 8 independent lanes so that the compiler vectorises them (the results do not depend on the
//! vector width), with an AVX2+FMA build of each chosen at run time on x86-64.

const LANES: usize = 8;

/// `exp(x)` for `x ≤ 0` (Cephes `expf`: x = n·ln2 + r, degree-6 polynomial, ≈1 ulp); 0 below −87.33, where
/// the result would be subnormal (torch's vectorised exp flushes there too, down to −103).
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    const MAGIC: f32 = 12_582_912.0; // 1.5·2^23: adding and subtracting rounds to an integer
    let xc = x.clamp(-87.336_55, 0.0);
    let t = xc * LOG2E + MAGIC;
    let n = t - MAGIC;
    let r = xc - n * C1 - n * C2;
    let p = ((((1.987_569_2e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 0.166_666_65)
        * r
        + 0.5;
    let y = p * (r * r) + r + 1.0;
    // 2^n from the integer in t's low mantissa bits (n ∈ [−126, 0]), without a float→int conversion, which
    // does not vectorise (Rust's `as` saturates).
    let scale = f32::from_bits(t.to_bits().wrapping_sub(0x4B40_0000 - 127) << 23);
    if x < -87.336_55 {
        0.0
    } else {
        y * scale
    }
}

#[inline(always)]
fn max_impl(s: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; LANES];
    let mut chunks = s.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a = if v > *a { v } else { *a };
        }
    }
    let mut m = acc.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    for &v in chunks.remainder() {
        m = m.max(v);
    }
    m
}

#[inline(always)]
fn sum_impl(s: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let mut chunks = s.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    let mut t = acc.iter().sum::<f32>();
    for &v in chunks.remainder() {
        t += v;
    }
    t
}

/// Σ exp(s_j − max) without storing the exponentials.
#[inline(always)]
fn sum_exp_impl(s: &[f32], max: f32) -> f32 {
    let mut acc = [0f32; LANES];
    let mut chunks = s.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += exp_neg(v - max);
        }
    }
    let mut t = acc.iter().sum::<f32>();
    for &v in chunks.remainder() {
        t += exp_neg(v - max);
    }
    t
}

#[inline(always)]
fn softmax_impl(d: &mut [f32]) {
    let max = max_impl(d);
    for y in d.iter_mut() {
        *y = exp_neg(*y - max);
    }
    let inv = 1.0 / sum_impl(d);
    for y in d.iter_mut() {
        *y *= inv;
    }
}

#[inline(always)]
fn log_sum_exp_impl(s: &[f32]) -> f32 {
    let max = max_impl(s);
    if max == f32::NEG_INFINITY {
        return max;
    }
    max + sum_exp_impl(s, max).ln()
}

/// `erf(x)` as torch's vectorised CPU kernels compute it (Abramowitz–Stegun 7.1.26, |error| ≤ 1.5e-7),
/// which its exact GELU uses: `sign(x)·(1 − t·P(t)·exp(−x²))`, `t = 1/(1 + 0.3275911·|x|)`.
#[inline(always)]
fn erf_as(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (0.327_591_1 * a + 1.0);
    let r =
        (((1.061_405_4 * t - 1.453_152) * t + 1.421_413_8) * t - 0.284_496_74) * t + 0.254_829_6;
    let e = 1.0 - r * t * exp_neg(-(x * x));
    e.copysign(x)
}

#[inline(always)]
fn bias_layer_norm_gelu_impl(r: &mut [f32], bias: &[f32], w: &[f32], b: &[f32], eps: f32) {
    for (v, bi) in r.iter_mut().zip(bias) {
        *v += bi;
    }
    let n = r.len() as f32;
    let mean = sum_impl(r) / n;
    let mut acc = [0f32; LANES];
    let mut chunks = r.chunks_exact(LANES);
    for c in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += (v - mean) * (v - mean);
        }
    }
    let mut ss = acc.iter().sum::<f32>();
    for &v in chunks.remainder() {
        ss += (v - mean) * (v - mean);
    }
    let rstd = 1.0 / (ss / n + eps).sqrt();
    for ((v, wi), bi) in r.iter_mut().zip(w).zip(b) {
        let y = (*v - mean) * rstd * wi + bi;
        *v = y * 0.5 * (1.0 + erf_as(y * std::f32::consts::FRAC_1_SQRT_2));
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn bias_layer_norm_gelu_avx2(r: &mut [f32], bias: &[f32], w: &[f32], b: &[f32], eps: f32) {
    bias_layer_norm_gelu_impl(r, bias, w, b, eps)
}

/// `r ← gelu(layer_norm(r + bias)·w + b)`, GELU exact (erf).
pub(super) fn bias_layer_norm_gelu(r: &mut [f32], bias: &[f32], w: &[f32], b: &[f32], eps: f32) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { bias_layer_norm_gelu_avx2(r, bias, w, b, eps) };
    }
    bias_layer_norm_gelu_impl(r, bias, w, b, eps)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn softmax_avx2(d: &mut [f32]) {
    softmax_impl(d)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn log_sum_exp_avx2(s: &[f32]) -> f32 {
    log_sum_exp_impl(s)
}

#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *HAS.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"))
}

/// `d ← softmax(d)`.
pub(super) fn softmax_row(d: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { softmax_avx2(d) };
    }
    softmax_impl(d)
}

/// `log Σ exp(s_j)`.
pub(super) fn log_sum_exp(s: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { log_sum_exp_avx2(s) };
    }
    log_sum_exp_impl(s)
}

#[cfg(test)]
mod tests {
    #[test]
    fn exp_neg_is_accurate() {
        let mut worst = 0f64;
        let mut x = -87.3f32;
        while x <= 0.0 {
            let e = super::exp_neg(x) as f64;
            let r = (x as f64).exp();
            worst = worst.max(((e - r) / r).abs());
            x += 0.0137;
        }
        assert!(worst < 3e-7, "relative error {worst}");
        assert_eq!(super::exp_neg(0.0), 1.0);
        assert_eq!(super::exp_neg(-200.0), 0.0);
        assert_eq!(super::exp_neg(f32::NEG_INFINITY), 0.0);
    }

    /// The portable build and the AVX2 build of each kernel give the same bits (no FMA contraction; the
    /// lane layout is fixed).
    #[test]
    fn portable_and_dispatched_kernels_agree() {
        let s: Vec<f32> = (0..1001)
            .map(|i| ((i * 7919) % 1013) as f32 * 0.091 - 60.0)
            .collect();
        let (mut a, mut b) = (s.clone(), s.clone());
        super::softmax_impl(&mut a);
        super::softmax_row(&mut b);
        assert_eq!(a, b);
        assert_eq!(
            super::log_sum_exp_impl(&s).to_bits(),
            super::log_sum_exp(&s).to_bits()
        );
        let w: Vec<f32> = (0..192).map(|i| 0.5 + (i % 7) as f32 * 0.1).collect();
        let bias: Vec<f32> = (0..192).map(|i| (i % 5) as f32 * 0.2 - 0.4).collect();
        let (mut a, mut b) = (s[..192].to_vec(), s[..192].to_vec());
        super::bias_layer_norm_gelu_impl(&mut a, &bias, &w, &bias, 1e-5);
        super::bias_layer_norm_gelu(&mut b, &bias, &w, &bias, 1e-5);
        assert_eq!(a, b);
    }

    #[test]
    fn erf_is_accurate() {
        let mut worst = 0f64;
        let mut x = -6.0f32;
        while x <= 6.0 {
            let e = super::erf_as(x) as f64;
            worst = worst.max((e - candle_core::cpu::erf::erf_f64(x as f64)).abs());
            x += 0.00731;
        }
        assert!(worst < 5e-7, "erf error {worst}");
    }

    #[test]
    fn softmax_and_lse_match_f64() {
        let s: Vec<f32> = (0..37)
            .map(|i| ((i * 7919) % 101) as f32 * 0.37 - 20.0)
            .collect();
        let mut d = s.clone();
        super::softmax_row(&mut d);
        let lse = s.iter().map(|&v| (v as f64).exp()).sum::<f64>().ln();
        for (p, &v) in d.iter().zip(&s) {
            assert!((*p as f64 - (v as f64 - lse).exp()).abs() < 1e-6);
        }
        assert!((super::log_sum_exp(&s) as f64 - lse).abs() < 1e-5);
    }
}
