//! Sampling a channel-first map at sparse points the way PyTorch's `grid_sample` does with
//! `align_corners=False` and zero padding, in f32, so that XFeat's scores and descriptors match the
//! reference bit for bit where the arithmetic allows.
//!
//! XFeat normalizes a point (x, y) of the full-resolution image by that image's size, g = 2·x/(W−1) − 1,
//! and `grid_sample` maps g back onto the sampled map of width w as ((g + 1)·w − 1)/2. With
//! w = W/8 this is not x/8: the (W−1) against W mismatch is in the reference, and kept here.

/// A map of `channels` × `height` × `width` f32 values, row-major per channel.
#[derive(Clone, Copy, Debug)]
pub struct MapRef<'a> {
    pub data: &'a [f32],
    pub channels: usize,
    pub height: usize,
    pub width: usize,
}

impl MapRef<'_> {
    fn at(&self, c: usize, y: i64, x: i64) -> f32 {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return 0.0; // zero padding
        }
        self.data[(c * self.height + y as usize) * self.width + x as usize]
    }
}

/// The point's position on a map of `map_size` cells, from a position on an image of
/// `image_size` pixels: normalize as XFeat does, unnormalize as `grid_sample` does.
pub fn source_coordinate(p: f32, image_size: usize, map_size: usize) -> f32 {
    let g = 2.0f32 * (p / (image_size as f32 - 1.0)) - 1.0;
    ((g + 1.0) * map_size as f32 - 1.0) / 2.0
}

/// `grid_sample(mode='nearest')`: rounds half to even (`nearbyint`).
pub fn sample_nearest(map: MapRef, x: f32, y: f32, out: &mut [f32]) {
    let ix = x.round_ties_even() as i64;
    let iy = y.round_ties_even() as i64;
    for (c, o) in out.iter_mut().enumerate().take(map.channels) {
        *o = map.at(c, iy, ix);
    }
}

/// `grid_sample(mode='bilinear')`.
pub fn sample_bilinear(map: MapRef, x: f32, y: f32, out: &mut [f32]) {
    let x0 = x.floor();
    let y0 = y.floor();
    let (x1, y1) = (x0 + 1.0, y0 + 1.0);
    let nw = (x1 - x) * (y1 - y);
    let ne = (x - x0) * (y1 - y);
    let sw = (x1 - x) * (y - y0);
    let se = (x - x0) * (y - y0);
    let (ix0, iy0) = (x0 as i64, y0 as i64);
    for (c, o) in out.iter_mut().enumerate().take(map.channels) {
        *o = map.at(c, iy0, ix0) * nw
            + map.at(c, iy0, ix0 + 1) * ne
            + map.at(c, iy0 + 1, ix0) * sw
            + map.at(c, iy0 + 1, ix0 + 1) * se;
    }
}

/// Keys' cubic convolution with PyTorch's A = −0.75, the four weights for a fractional offset t.
fn cubic_weights(t: f32) -> [f32; 4] {
    const A: f32 = -0.75;
    let near = |x: f32| ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
    let far = |x: f32| ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A;
    [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)]
}

/// `grid_sample(mode='bicubic')`: 4×4 taps, rows first, zero outside the map.
pub fn sample_bicubic(map: MapRef, x: f32, y: f32, out: &mut [f32]) {
    let x0 = x.floor();
    let y0 = y.floor();
    let wx = cubic_weights(x - x0);
    let wy = cubic_weights(y - y0);
    let (ix0, iy0) = (x0 as i64 - 1, y0 as i64 - 1);
    for (c, o) in out.iter_mut().enumerate().take(map.channels) {
        let mut rows = [0f32; 4];
        for (j, row) in rows.iter_mut().enumerate() {
            let yy = iy0 + j as i64;
            *row = map.at(c, yy, ix0) * wx[0]
                + map.at(c, yy, ix0 + 1) * wx[1]
                + map.at(c, yy, ix0 + 2) * wx[2]
                + map.at(c, yy, ix0 + 3) * wx[3];
        }
        *o = rows[0] * wy[0] + rows[1] * wy[1] + rows[2] * wy[2] + rows[3] * wy[3];
    }
}

/// `F.interpolate(mode='bilinear', align_corners=False)` of one plane, PyTorch's CPU arithmetic:
/// the scale in/out in f32, source (dst + ½)·scale − ½ clamped at 0, columns blended first.
pub fn resize_bilinear(
    plane: &[f32],
    width: usize,
    height: usize,
    out_width: usize,
    out_height: usize,
) -> Vec<f32> {
    let taps = |n_in: usize, n_out: usize| -> Vec<(usize, usize, f32, f32)> {
        let scale = n_in as f32 / n_out as f32;
        (0..n_out)
            .map(|d| {
                let src = (scale * (d as f32 + 0.5) - 0.5).max(0.0);
                let i0 = (src as usize).min(n_in - 1);
                let i1 = (i0 + 1).min(n_in - 1);
                let l1 = src - i0 as f32;
                (i0, i1, 1.0 - l1, l1)
            })
            .collect()
    };
    let (xs, ys) = (taps(width, out_width), taps(height, out_height));
    let mut out = Vec::with_capacity(out_width * out_height);
    for &(y0, y1, wy0, wy1) in &ys {
        let (r0, r1) = (&plane[y0 * width..], &plane[y1 * width..]);
        for &(x0, x1, wx0, wx1) in &xs {
            out.push(wy0 * (wx0 * r0[x0] + wx1 * r0[x1]) + wy1 * (wx0 * r1[x0] + wx1 * r1[x1]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(width: usize, height: usize) -> Vec<f32> {
        (0..height)
            .flat_map(|y| (0..width).map(move |x| (3 * x + 5 * y) as f32))
            .collect()
    }

    #[test]
    fn bilinear_reproduces_a_ramp_and_bicubic_interpolates_the_samples() {
        let data = ramp(8, 6);
        let map = MapRef {
            data: &data,
            channels: 1,
            height: 6,
            width: 8,
        };
        let mut out = [0f32];
        for &(x, y) in &[(2.25f32, 1.5f32), (4.0, 3.0), (5.7, 2.2)] {
            sample_bilinear(map, x, y, &mut out);
            assert!(
                (out[0] - (3.0 * x + 5.0 * y)).abs() < 1e-4,
                "bilinear {x},{y}: {}",
                out[0]
            );
        }
        // Keys' kernel with A = −0.75 passes through the samples (not through every ramp value:
        // only A = −0.5 reproduces linear functions) and sums to one.
        sample_bicubic(map, 4.0, 3.0, &mut out);
        assert!((out[0] - 27.0).abs() < 1e-4);
        let ones = vec![2.5f32; 48];
        let flat = MapRef { data: &ones, ..map };
        sample_bicubic(flat, 3.3, 2.6, &mut out);
        assert!((out[0] - 2.5).abs() < 1e-5);
        // Midway between samples the kernel is symmetric, so a ramp's midpoint is exact.
        sample_bicubic(map, 3.5, 2.5, &mut out);
        assert!((out[0] - (3.0 * 3.5 + 5.0 * 2.5)).abs() < 1e-3);
    }

    #[test]
    fn samples_outside_fade_to_zero_and_nearest_rounds_half_to_even() {
        let data = vec![1f32; 16];
        let map = MapRef {
            data: &data,
            channels: 1,
            height: 4,
            width: 4,
        };
        let mut out = [0f32];
        sample_bilinear(map, -0.5, 1.0, &mut out);
        assert!((out[0] - 0.5).abs() < 1e-6);
        sample_nearest(map, 3.5, 1.0, &mut out); // rounds to 4: outside
        assert_eq!(out[0], 0.0);
        sample_nearest(map, 2.5, 1.0, &mut out); // rounds to 2: inside
        assert_eq!(out[0], 1.0);
    }

    #[test]
    fn cubic_weights_sum_to_one() {
        for t in [0.0f32, 0.1, 0.5, 0.9] {
            let s: f32 = cubic_weights(t).iter().sum();
            assert!((s - 1.0).abs() < 1e-6);
        }
        assert_eq!(cubic_weights(0.0), [0.0, 1.0, 0.0, 0.0]);
    }

    #[test]
    fn the_source_coordinate_keeps_the_references_size_mismatch() {
        // On the full-size map the point moves by x/(W−1) − 0.5: −0.5 at the left edge, +0.5 at the right.
        assert!((source_coordinate(0.0, 512, 512) + 0.5).abs() < 1e-6);
        assert!((source_coordinate(511.0, 512, 512) - 511.5).abs() < 1e-3);
        // On the 1/8 map: 8·x/8 ... ≈ x/8 − 0.5 + small.
        let s = source_coordinate(256.0, 512, 64);
        assert!((s - (256.0 * 64.0 / 511.0 - 0.5)).abs() < 1e-4);
    }

    #[test]
    fn resize_keeps_a_ramp_and_the_same_size_is_a_copy() {
        let data = ramp(10, 6);
        assert_eq!(resize_bilinear(&data, 10, 6, 10, 6), data);
        let half = resize_bilinear(&data, 10, 6, 5, 3);
        // Downscaling by 2 samples halfway between source pixels: (2x + ½, 2y + ½).
        assert!((half[4] - (3.0 * 8.5 + 5.0 * 0.5)).abs() < 1e-4);
    }
}
