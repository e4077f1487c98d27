//! Meshfacto's smoothing losses (SPEC §5), each returning its value and its gradient with
//! respect to the vertex positions, so they can be chained into the marching-tets VJP.
//!
//! All losses are means (over vertices, edges or adjacent face pairs), so their scale does not
//! grow with the mesh size. Faces must index `positions` (see [`super::TriMesh::validate`]).

use super::trimesh::{
    add_assign, cross, dot, edge_faces, norm, scale, sub, unique_edges, vertex_neighbors,
};

/// Value and gradient (one entry per vertex) of a loss.
#[derive(Debug, Clone, PartialEq)]
pub struct LossGrad {
    /// The loss value.
    pub value: f64,
    /// dL/dv per vertex.
    pub grad: Vec<[f64; 3]>,
}

impl LossGrad {
    fn zero(n: usize) -> Self {
        Self {
            value: 0.0,
            grad: vec![[0.0; 3]; n],
        }
    }
}

/// Adds the gradient of (1/V)·Σ_i ‖u_i‖ into `grad_u` (dL/du_i = u_i/‖u_i‖/V, and 0 where
/// u_i = 0: the subgradient of the norm at zero) and returns the value.
fn mean_norm(u: &[[f64; 3]], grad_u: &mut [[f64; 3]]) -> f64 {
    let n = u.len().max(1) as f64;
    let mut value = 0.0;
    for (ui, gi) in u.iter().zip(grad_u.iter_mut()) {
        let l = norm(*ui);
        value += l;
        *gi = if l > 0.0 {
            scale(*ui, 1.0 / (l * n))
        } else {
            [0.0; 3]
        };
    }
    value / n
}

/// Uniform Laplacian, mean_i ‖v_i − mean_{j∈N(i)} v_j‖ (pytorch3d `uniform`; neighbours over
/// unique edges). Vertices with no neighbour contribute 0 (pytorch3d would add ‖v_i‖, which
/// is not translation invariant) but are still counted in the mean.
pub fn uniform_laplacian(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> LossGrad {
    let nbrs = vertex_neighbors(positions.len(), faces);
    let u: Vec<[f64; 3]> = positions
        .iter()
        .zip(&nbrs)
        .map(|(&v, nb)| {
            if nb.is_empty() {
                return [0.0; 3];
            }
            let mut m = [0.0; 3];
            for &j in nb {
                add_assign(&mut m, positions[j as usize]);
            }
            sub(v, scale(m, 1.0 / nb.len() as f64))
        })
        .collect();
    let mut gu = vec![[0.0; 3]; u.len()];
    let mut out = LossGrad::zero(positions.len());
    out.value = mean_norm(&u, &mut gu);
    for (i, nb) in nbrs.iter().enumerate() {
        if nb.is_empty() {
            continue;
        }
        add_assign(&mut out.grad[i], gu[i]);
        let back = scale(gu[i], -1.0 / nb.len() as f64);
        for &j in nb {
            add_assign(&mut out.grad[j as usize], back);
        }
    }
    out
}

/// Which of pytorch3d's cotangent Laplacian losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CotVariant {
    /// `cot`: ‖(Σ_j w_ij v_j)·n_i − v_i‖ with n_i = 1/Σ_j w_ij where that sum is > 0, and
    /// n_i = Σ_j w_ij unchanged otherwise (pytorch3d's exact behaviour).
    Cot,
    /// `cotcurv`: ‖(Σ_j w_ij v_j − (Σ_j w_ij)·v_i)·0.25/A_i‖, A_i the summed area of the faces
    /// around i (0.25/A_i replaced by 0 where A_i = 0).
    CotCurv,
}

/// Cotangent weights of pytorch3d's `cot_laplacian`, frozen at one vertex configuration.
///
/// w_ij = Σ over faces with edge ij of cot(angle opposite ij), computed as
/// (b² + c² − a²)/(4·area) with Heron's area clamped below at √1e-12 (pytorch3d's eps); A_i is
/// the sum of (clamped) face areas at i. As in pytorch3d (`torch.no_grad()`), the weights are
/// constants for the gradient: [`CotWeights::loss`] differentiates only the v in L·v.
#[derive(Debug, Clone)]
pub struct CotWeights {
    /// Per vertex: (neighbour, w_ij).
    rows: Vec<Vec<(u32, f64)>>,
    /// Per vertex: Σ of incident face areas.
    vertex_area: Vec<f64>,
}

impl CotWeights {
    /// Computes the weights at `positions`.
    pub fn new(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> Self {
        let n = positions.len();
        let mut entries: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        let mut vertex_area = vec![0.0; n];
        for f in faces {
            let [v0, v1, v2] = f.map(|v| positions[v as usize]);
            let a = norm(sub(v1, v2));
            let b = norm(sub(v0, v2));
            let c = norm(sub(v0, v1));
            let s = 0.5 * (a + b + c);
            let area = (s * (s - a) * (s - b) * (s - c)).max(1e-12).sqrt();
            let (a2, b2, c2) = (a * a, b * b, c * c);
            let cots = [(b2 + c2 - a2), (a2 + c2 - b2), (a2 + b2 - c2)].map(|x| x / area / 4.0);
            // Angle at corner k is opposite the edge of the other two corners.
            for (k, cot) in cots.into_iter().enumerate() {
                let (i, j) = (f[(k + 1) % 3], f[(k + 2) % 3]);
                entries[i as usize].push((j, cot));
                entries[j as usize].push((i, cot));
            }
            for &v in f {
                vertex_area[v as usize] += area;
            }
        }
        let rows = entries
            .into_iter()
            .map(|mut row| {
                row.sort_by_key(|e| e.0);
                let mut merged: Vec<(u32, f64)> = Vec::with_capacity(row.len());
                for (j, w) in row {
                    match merged.last_mut() {
                        Some(last) if last.0 == j => last.1 += w,
                        _ => merged.push((j, w)),
                    }
                }
                merged
            })
            .collect();
        Self { rows, vertex_area }
    }

    /// The loss mean_i ‖u_i‖ of `variant` at `positions`, with these weights held constant.
    pub fn loss(&self, variant: CotVariant, positions: &[[f64; 3]]) -> LossGrad {
        let n = positions.len();
        // u_i = c_i·(Σ_j w_ij v_j) − d_i·v_i.
        let coef: Vec<(f64, f64)> = self
            .rows
            .iter()
            .zip(&self.vertex_area)
            .map(|(row, &area)| {
                let sum: f64 = row.iter().map(|e| e.1).sum();
                match variant {
                    CotVariant::Cot => (if sum > 0.0 { 1.0 / sum } else { sum }, 1.0),
                    CotVariant::CotCurv => {
                        let c = if area > 0.0 { 0.25 / area } else { 0.0 };
                        (c, c * sum)
                    }
                }
            })
            .collect();
        let u: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let mut lv = [0.0; 3];
                for &(j, w) in &self.rows[i] {
                    add_assign(&mut lv, scale(positions[j as usize], w));
                }
                sub(scale(lv, coef[i].0), scale(positions[i], coef[i].1))
            })
            .collect();
        let mut gu = vec![[0.0; 3]; n];
        let mut out = LossGrad::zero(n);
        out.value = mean_norm(&u, &mut gu);
        for i in 0..n {
            add_assign(&mut out.grad[i], scale(gu[i], -coef[i].1));
            for &(j, w) in &self.rows[i] {
                add_assign(&mut out.grad[j as usize], scale(gu[i], coef[i].0 * w));
            }
        }
        out
    }
}

/// pytorch3d's `cot` / `cotcurv` Laplacian smoothing at `positions`; the weights are computed
/// at `positions` and treated as constants in the gradient (see [`CotWeights`]).
pub fn cot_laplacian(positions: &[[f64; 3]], faces: &[[u32; 3]], variant: CotVariant) -> LossGrad {
    CotWeights::new(positions, faces).loss(variant, positions)
}

/// Edge-length regularity, mean_e (ℓ_e − ℓ̄)² over unique edges, ℓ̄ the mean edge length
/// (differentiated through: its term vanishes since Σ_e (ℓ_e − ℓ̄) = 0). Zero-length edges
/// get the zero subgradient of ℓ.
pub fn edge_length_loss(positions: &[[f64; 3]], faces: &[[u32; 3]]) -> LossGrad {
    let edges = unique_edges(faces);
    let mut out = LossGrad::zero(positions.len());
    if edges.is_empty() {
        return out;
    }
    let m = edges.len() as f64;
    let lengths: Vec<f64> = edges
        .iter()
        .map(|&[a, b]| norm(sub(positions[a as usize], positions[b as usize])))
        .collect();
    let mean = lengths.iter().sum::<f64>() / m;
    out.value = lengths.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / m;
    for (&[a, b], &l) in edges.iter().zip(&lengths) {
        if l == 0.0 {
            continue;
        }
        let d = sub(positions[a as usize], positions[b as usize]);
        let g = scale(d, 2.0 * (l - mean) / (m * l));
        add_assign(&mut out.grad[a as usize], g);
        add_assign(&mut out.grad[b as usize], scale(g, -1.0));
    }
    out
}

/// Normal low-pass, mean over pairs of faces sharing an edge of (1 − nₐ·n_b)·|nₐ·n_b|^k
/// (k = 0 penalizes every bend, k = 2 spares sharp creases where nₐ·n_b ≈ 0; SPEC §5). At a
/// non-manifold edge every pair of its faces counts. Pairs with a zero-area face count in the
/// mean with value 0 and no gradient (their normal is undefined).
pub fn normal_lowpass(positions: &[[f64; 3]], faces: &[[u32; 3]], k: f64) -> LossGrad {
    let raw: Vec<[f64; 3]> = faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| positions[v as usize]);
            cross(sub(b, a), sub(c, a))
        })
        .collect();
    let lens: Vec<f64> = raw.iter().map(|&m| norm(m)).collect();
    let unit: Vec<[f64; 3]> = raw
        .iter()
        .zip(&lens)
        .map(|(&m, &l)| if l > 0.0 { scale(m, 1.0 / l) } else { [0.0; 3] })
        .collect();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for e in edge_faces(faces) {
        for x in 0..e.faces.len() {
            for y in x + 1..e.faces.len() {
                pairs.push((e.faces[x] as usize, e.faces[y] as usize));
            }
        }
    }
    let mut out = LossGrad::zero(positions.len());
    if pairs.is_empty() {
        return out;
    }
    let np = pairs.len() as f64;
    // dL/dn per face (unit normal), then through n = m/|m| and m = (v1 − v0) × (v2 − v0).
    let mut d_unit = vec![[0.0; 3]; faces.len()];
    let mut value = 0.0;
    for (a, b) in pairs {
        if lens[a] == 0.0 || lens[b] == 0.0 {
            continue;
        }
        let c = dot(unit[a], unit[b]);
        let ac = c.abs();
        let pow_k = if k == 0.0 { 1.0 } else { ac.powf(k) };
        value += (1.0 - c) * pow_k;
        let d_pow = if k == 0.0 || ac == 0.0 {
            0.0
        } else {
            k * ac.powf(k - 1.0) * c.signum()
        };
        let dc = (-pow_k + (1.0 - c) * d_pow) / np;
        add_assign(&mut d_unit[a], scale(unit[b], dc));
        add_assign(&mut d_unit[b], scale(unit[a], dc));
    }
    out.value = value / np;
    for (f, face) in faces.iter().enumerate() {
        if lens[f] == 0.0 {
            continue;
        }
        let n = unit[f];
        let g = d_unit[f];
        let d_m = scale(sub(g, scale(n, dot(n, g))), 1.0 / lens[f]);
        let [p0, p1, p2] = face.map(|v| positions[v as usize]);
        let (e1, e2) = (sub(p1, p0), sub(p2, p0));
        let d_e1 = cross(e2, d_m);
        let d_e2 = cross(d_m, e1);
        add_assign(&mut out.grad[face[1] as usize], d_e1);
        add_assign(&mut out.grad[face[2] as usize], d_e2);
        add_assign(
            &mut out.grad[face[0] as usize],
            scale(add_sum(d_e1, d_e2), -1.0),
        );
    }
    out
}

fn add_sum(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Weights of the smoothing recipe (SPEC §5, Meshfacto).
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothingRecipe {
    /// λ of [`uniform_laplacian`]; 10 (SPEC §5, Meshfacto recipe).
    pub uniform_laplacian: f64,
    /// λ of [`edge_length_loss`]; 10 (SPEC §5, Meshfacto recipe).
    pub edge_length: f64,
    /// λ of [`normal_lowpass`]; SPEC gives none, 1 *chosen* (the recipe test passes with it).
    pub normal_lowpass: f64,
    /// Exponent k of [`normal_lowpass`]; 2 keeps sharp edges (SPEC §5).
    pub normal_k: f64,
}

impl Default for SmoothingRecipe {
    fn default() -> Self {
        Self {
            uniform_laplacian: 10.0,
            edge_length: 10.0,
            normal_lowpass: 1.0,
            normal_k: 2.0,
        }
    }
}

impl SmoothingRecipe {
    /// λ-weighted sum of the recipe's losses, with its gradient.
    pub fn loss(&self, positions: &[[f64; 3]], faces: &[[u32; 3]]) -> LossGrad {
        let mut out = LossGrad::zero(positions.len());
        let terms = [
            (self.uniform_laplacian, uniform_laplacian(positions, faces)),
            (self.edge_length, edge_length_loss(positions, faces)),
            (
                self.normal_lowpass,
                normal_lowpass(positions, faces, self.normal_k),
            ),
        ];
        for (lambda, term) in terms {
            if lambda == 0.0 {
                continue;
            }
            out.value += lambda * term.value;
            for (g, t) in out.grad.iter_mut().zip(&term.grad) {
                add_assign(g, scale(*t, lambda));
            }
        }
        out
    }
}
