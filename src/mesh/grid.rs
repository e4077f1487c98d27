//! A jittered Freudenthal/Kuhn tetrahedralization of a regular grid (6 tets per cube, all
//! cubes split along the same main diagonal, so neighbouring cubes share faces): test and
//! benchmark input for marching tetrahedra until the CGAL Delaunay is plugged in.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A tetrahedralized grid.
#[derive(Debug, Clone)]
pub struct TetGrid {
    /// Grid points, x fastest.
    pub positions: Vec<[f64; 3]>,
    /// Tets, each positively oriented (det[b − a, c − a, d − a] > 0) before jitter; a jitter
    /// below ≈ 0.2 spacing keeps them so (the smallest altitude of a Kuhn tet is spacing/√2).
    pub tets: Vec<[u32; 4]>,
}

/// `cells` cubes per axis of side `spacing` from `origin`; each point is moved by a uniform
/// random offset in [−jitter, jitter]³·spacing (seeded, reproducible).
pub fn kuhn_grid(cells: usize, spacing: f64, origin: [f64; 3], jitter: f64, seed: u64) -> TetGrid {
    let n = cells + 1;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut positions = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let mut p = [i, j, k].map(|c| c as f64 * spacing);
                for (c, o) in p.iter_mut().zip(origin) {
                    *c += o + rng.gen_range(-jitter..=jitter) * spacing;
                }
                positions.push(p);
            }
        }
    }
    let id = |i: usize, j: usize, k: usize| (i + n * (j + n * k)) as u32;
    // Paths 0 → 7 through the cube corners along the 6 axis orders; corner bit a = axis a.
    const ORDERS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut tets = Vec::with_capacity(cells * cells * cells * 6);
    for k in 0..cells {
        for j in 0..cells {
            for i in 0..cells {
                for order in ORDERS {
                    let mut corner = [0usize; 3];
                    let mut tet = [id(i, j, k); 4];
                    for (step, &axis) in order.iter().enumerate() {
                        corner[axis] = 1;
                        tet[step + 1] = id(i + corner[0], j + corner[1], k + corner[2]);
                    }
                    // Odd axis orders give negative tets: swap two vertices to make them positive.
                    let odd = matches!(order, [0, 2, 1] | [1, 0, 2] | [2, 1, 0]);
                    if odd {
                        tet.swap(2, 3);
                    }
                    tets.push(tet);
                }
            }
        }
    }
    TetGrid { positions, tets }
}
