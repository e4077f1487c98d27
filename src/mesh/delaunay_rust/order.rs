//! Insertion order: BRIO rounds, each sorted along a 3D Hilbert curve.

use super::RustDelaunayOptions;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Bits per axis of the Hilbert key (3 × 21 = 63 bits).
const HILBERT_BITS: u32 = 21;

/// Skilling's transform ("Programming the Hilbert curve", 2004) of quantized coordinates to the
/// position along a 3D Hilbert curve.
fn hilbert_key(mut x: [u32; 3]) -> u64 {
    let top = 1u32 << (HILBERT_BITS - 1);
    let mut q = top;
    while q > 1 {
        let low = q - 1;
        for i in 0..3 {
            if x[i] & q != 0 {
                x[0] ^= low;
            } else {
                let t = (x[0] ^ x[i]) & low;
                x[0] ^= t;
                x[i] ^= t;
            }
        }
        q >>= 1;
    }
    x[1] ^= x[0];
    x[2] ^= x[1];
    let mut t = 0;
    q = top;
    while q > 1 {
        if x[2] & q != 0 {
            t ^= q - 1;
        }
        q >>= 1;
    }
    for c in &mut x {
        *c ^= t;
    }
    let mut key = 0u64;
    for b in (0..HILBERT_BITS).rev() {
        for c in &x {
            key = (key << 1) | u64::from((c >> b) & 1);
        }
    }
    key
}

/// BRIO insertion order: a seeded shuffle cut into rounds of halving size from the end, each round
/// sorted along the Hilbert curve of the bounding cube.
pub(super) fn insertion_order(points: &[[f64; 3]], options: &RustDelaunayOptions) -> Vec<u32> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    let max_cell = f64::from((1u32 << HILBERT_BITS) - 1);
    let scale = if extent > 0.0 { max_cell / extent } else { 0.0 };
    let mut keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = std::array::from_fn(|k| ((p[k] - lo[k]) * scale).clamp(0.0, max_cell) as u32);
            (hilbert_key(q), i as u32)
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    keyed.shuffle(&mut rng);
    let mut end = keyed.len();
    while end > options.brio_min_round.max(1) {
        let start = end / 2;
        keyed[start..end].sort_unstable();
        end = start;
    }
    keyed[..end].sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hilbert_neighbours_differ_by_one() {
        // A Hilbert curve visits adjacent cells consecutively: sorted keys of a full 4³ block
        // (the low corner of the 2^21 grid) step to a face neighbour each time.
        let mut cells: Vec<(u64, [u32; 3])> = Vec::new();
        for x in 0..4 {
            for y in 0..4 {
                for z in 0..4 {
                    cells.push((hilbert_key([x, y, z]), [x, y, z]));
                }
            }
        }
        cells.sort_unstable();
        for w in cells.windows(2) {
            let dist: u32 = (0..3).map(|k| w[0].1[k].abs_diff(w[1].1[k])).sum();
            assert_eq!(dist, 1, "{:?} -> {:?}", w[0], w[1]);
        }
    }
}
