//! Differentiable marching tetrahedra (SPEC §5, MILo): the zero level set of an SDF sampled at
//! the pivots of a tetrahedralization, as a welded, consistently oriented triangle mesh.
//!
//! Sign convention: sdf > 0 is free space (outside); a pivot with sdf ≤ 0 counts as inside, so
//! every crossed edge has f_i ≠ f_j. Each crossed edge (i, j) gives one vertex,
//! v = (f_i p_j − f_j p_i)/(f_i − f_j), shared by every tet around that edge (welded by the sorted
//! edge). Faces are oriented so that their normals point to sdf > 0, whatever the orientation of
//! the input tets.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use super::trimesh::TriMesh;
use super::MeshError;

/// Options of [`marching_tets`].
#[derive(Debug, Clone, Default)]
pub struct MarchingTetsOptions {
    /// Per-pivot scale (same unit as the positions). When set, a face is dropped if one of its
    /// crossed edges (i, j) is longer than scale_i + scale_j (SPEC §5, MILo's filter against
    /// faces spanning empty space). `None` (default): keep every face.
    pub edge_filter_scales: Option<Vec<f64>>,
}

/// Output of [`marching_tets`]: the mesh and, per output vertex, where it came from.
#[derive(Debug, Clone, Default)]
pub struct MarchingTetsOutput {
    /// The welded mesh (no normals or colours).
    pub mesh: TriMesh,
    /// For each output vertex, the crossed pivot edge (i, j), i < j.
    pub vertex_edges: Vec<[u32; 2]>,
    /// For each output vertex, t = f_i/(f_i − f_j), so v = (1 − t)·p_i + t·p_j.
    pub vertex_t: Vec<f64>,
    /// Faces dropped by the edge filter.
    pub filtered_faces: usize,
}

/// Hasher for packed edge keys: the keys are trusted (our own indices), so a multiplicative
/// mix replaces SipHash, which dominated the welding time (measured: `examples/mesh_bench.rs`).
#[derive(Default)]
struct EdgeHasher(u64);

impl Hasher for EdgeHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, k: u64) {
        // Fibonacci hashing; fold the high half down since hashbrown uses the top bits.
        let h = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = h ^ (h >> 29);
    }
}

/// Even permutations of (0, 1, 2, 3) starting with each vertex: keep the tet's orientation
/// while putting vertex k first.
const EVEN_FROM: [[usize; 4]; 4] = [[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]];

/// Whether (a, b, c, d) is an even permutation of (0, 1, 2, 3).
fn is_even(p: [usize; 4]) -> bool {
    let mut inversions = 0;
    for i in 0..4 {
        for j in i + 1..4 {
            if p[i] > p[j] {
                inversions += 1;
            }
        }
    }
    inversions % 2 == 0
}

/// det[b − a, c − a, d − a] by Shewchuk's exact predicate (robust's orient3d is its negation).
fn tet_is_positive(p: [[f64; 3]; 4]) -> bool {
    let c = |v: [f64; 3]| robust::Coord3D {
        x: v[0],
        y: v[1],
        z: v[2],
    };
    robust::orient3d(c(p[0]), c(p[1]), c(p[2]), c(p[3])) <= 0.0
}

/// Extracts the zero level set of `sdf` over `tets`.
///
/// `positions` and `sdf` are per pivot; `tets` index them. A degenerate (zero-volume) tet is
/// treated as positively oriented. Errors on mismatched lengths, out-of-range tet indices or
/// non-finite SDF values.
pub fn marching_tets(
    positions: &[[f64; 3]],
    sdf: &[f64],
    tets: &[[u32; 4]],
    options: &MarchingTetsOptions,
) -> Result<MarchingTetsOutput, MeshError> {
    let n = positions.len();
    if sdf.len() != n {
        return Err(MeshError::Input(format!(
            "{} SDF values for {n} pivots",
            sdf.len()
        )));
    }
    if let Some(i) = sdf.iter().position(|f| !f.is_finite()) {
        return Err(MeshError::Input(format!("SDF of pivot {i} is {}", sdf[i])));
    }
    if let Some(s) = &options.edge_filter_scales {
        if s.len() != n {
            return Err(MeshError::Input(format!(
                "{} filter scales for {n} pivots",
                s.len()
            )));
        }
    }
    if let Some(t) = tets.iter().position(|t| t.iter().any(|&v| v as usize >= n)) {
        return Err(MeshError::Input(format!(
            "tet {t} {:?} indexes past {n} pivots",
            tets[t]
        )));
    }

    let mut out = MarchingTetsOutput::default();
    let mut vertex_of_edge: HashMap<u64, u32, BuildHasherDefault<EdgeHasher>> = HashMap::default();
    let mut vertex = |i: u32, j: u32, out: &mut MarchingTetsOutput| -> u32 {
        let key = (i.min(j), i.max(j));
        let packed = (u64::from(key.0) << 32) | u64::from(key.1);
        *vertex_of_edge.entry(packed).or_insert_with(|| {
            let (a, b) = (key.0 as usize, key.1 as usize);
            let (fa, fb) = (sdf[a], sdf[b]);
            let t = fa / (fa - fb);
            let (pa, pb) = (positions[a], positions[b]);
            let denom = fa - fb;
            let v = [0, 1, 2].map(|c| (fa * pb[c] - fb * pa[c]) / denom);
            out.mesh.positions.push(v);
            out.vertex_edges.push([key.0, key.1]);
            out.vertex_t.push(t);
            (out.mesh.positions.len() - 1) as u32
        })
    };
    let too_long = |i: u32, j: u32| -> bool {
        options.edge_filter_scales.as_ref().is_some_and(|s| {
            let (a, b) = (positions[i as usize], positions[j as usize]);
            let l2: f64 = (0..3).map(|c| (a[c] - b[c]).powi(2)).sum();
            let lim = s[i as usize] + s[j as usize];
            l2 > lim * lim
        })
    };

    for tet in tets {
        let outside = tet.map(|v| sdf[v as usize] > 0.0);
        let n_out = outside.iter().filter(|&&o| o).count();
        if n_out == 0 || n_out == 4 {
            continue;
        }
        let positive = tet_is_positive(tet.map(|v| positions[v as usize]));
        // Triangles as triples of crossed edges (pairs of local tet vertices), oriented for a
        // positive tet with normals towards the outside.
        let mut tris: [[(usize, usize); 3]; 2] = [[(0, 0); 3]; 2];
        let n_tris;
        if n_out == 1 || n_out == 3 {
            let lone_is_outside = n_out == 1;
            let k = (0..4).find(|&k| outside[k] == lone_is_outside).unwrap_or(0);
            let [_, p, q, r] = EVEN_FROM[k];
            // (e_kp, e_kq, e_kr) has its normal away from k in a positive tet.
            tris[0] = if lone_is_outside {
                [(k, p), (k, r), (k, q)]
            } else {
                [(k, p), (k, q), (k, r)]
            };
            n_tris = 1;
        } else {
            let outs: Vec<usize> = (0..4).filter(|&k| outside[k]).collect();
            let ins: Vec<usize> = (0..4).filter(|&k| !outside[k]).collect();
            let (a, b) = (outs[0], outs[1]);
            let (c, d) = if is_even([a, b, ins[0], ins[1]]) {
                (ins[0], ins[1])
            } else {
                (ins[1], ins[0])
            };
            // Quad (ac, bc, bd, ad) has its normal towards {a, b} in a positive tet.
            tris[0] = [(a, c), (b, c), (b, d)];
            tris[1] = [(a, c), (b, d), (a, d)];
            n_tris = 2;
        }
        for tri in &mut tris[..n_tris] {
            if !positive {
                tri.swap(1, 2);
            }
            let edges = tri.map(|(x, y)| (tet[x], tet[y]));
            if edges.iter().any(|&(i, j)| too_long(i, j)) {
                out.filtered_faces += 1;
                continue;
            }
            let face = edges.map(|(i, j)| vertex(i, j, &mut out));
            out.mesh.faces.push(face);
        }
    }
    Ok(out)
}

/// Vector–Jacobian product of [`marching_tets`]: given dL/dvertices of its output, returns
/// (dL/dsdf, dL/dpivot_positions), both per pivot.
///
/// With D = f_i − f_j: ∂v/∂p_i = (1 − t)·I, ∂v/∂p_j = t·I, ∂v/∂f_i = (p_j − v)/D,
/// ∂v/∂f_j = (v − p_i)/D. The topology (which edges cross) is piecewise constant and gets no
/// gradient.
pub fn marching_tets_vjp(
    positions: &[[f64; 3]],
    sdf: &[f64],
    output: &MarchingTetsOutput,
    d_vertices: &[[f64; 3]],
) -> Result<(Vec<f64>, Vec<[f64; 3]>), MeshError> {
    let n = positions.len();
    if sdf.len() != n || d_vertices.len() != output.vertex_edges.len() {
        return Err(MeshError::Input(format!(
            "VJP lengths: {} pivots, {} SDF values, {} vertex gradients for {} vertices",
            n,
            sdf.len(),
            d_vertices.len(),
            output.vertex_edges.len()
        )));
    }
    let mut d_sdf = vec![0.0; n];
    let mut d_pos = vec![[0.0; 3]; n];
    for (k, (&[i, j], g)) in output.vertex_edges.iter().zip(d_vertices).enumerate() {
        let (i, j) = (i as usize, j as usize);
        if i >= n || j >= n {
            return Err(MeshError::Input(format!(
                "vertex {k} comes from edge ({i}, {j}) past {n} pivots"
            )));
        }
        let (fi, fj) = (sdf[i], sdf[j]);
        let den = fi - fj;
        let (pi, pj) = (positions[i], positions[j]);
        let v = [0, 1, 2].map(|c| (fi * pj[c] - fj * pi[c]) / den);
        let t = fi / den;
        for c in 0..3 {
            d_pos[i][c] += (1.0 - t) * g[c];
            d_pos[j][c] += t * g[c];
            d_sdf[i] += g[c] * (pj[c] - v[c]) / den;
            d_sdf[j] += g[c] * (v[c] - pi[c]) / den;
        }
    }
    Ok((d_sdf, d_pos))
}
