//! Pivots, marching tetrahedra and smoothers: gradients against central finite differences
//! (f64), and marching tets on analytic SDFs over a jittered Kuhn grid.

use glomesh::mesh::grid::kuhn_grid;
use glomesh::mesh::smoothers::{
    cot_laplacian, edge_length_loss, normal_lowpass, uniform_laplacian, CotVariant, CotWeights,
    LossGrad, SmoothingRecipe,
};
use glomesh::mesh::trimesh::{
    boundary_and_non_manifold_edges, connected_components, is_closed_and_oriented, unique_edges,
};
use glomesh::mesh::{
    gaussian_pivots, gaussian_pivots_vjp, marching_tets, marching_tets_vjp, quality_report,
    MarchingTetsOptions, QualityOptions, TriMesh,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const EPS: f64 = 1e-6;

fn assert_close(analytic: f64, numeric: f64, what: &str) {
    assert_close_tol(analytic, numeric, 1e-6, what);
}

fn assert_close_tol(analytic: f64, numeric: f64, rel: f64, what: &str) {
    let tol = rel * (1.0 + analytic.abs().max(numeric.abs()));
    assert!(
        (analytic - numeric).abs() <= tol,
        "{what}: analytic {analytic} vs finite difference {numeric}"
    );
}

#[test]
fn pivots_vjp_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..5 {
        let mean: [f64; 3] = [0, 1, 2].map(|_| rng.gen_range(-2.0..2.0));
        let log_scale: [f64; 3] = [0, 1, 2].map(|_| rng.gen_range(-3.0..0.5));
        let quat: [f64; 4] = [0, 1, 2, 3].map(|_| rng.gen_range(-1.0..1.0));
        let mut w = [[0.0; 3]; 9];
        for p in &mut w {
            *p = [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0));
        }
        let loss = |m: [f64; 3], s: [f64; 3], q: [f64; 4]| -> f64 {
            let p = gaussian_pivots(m, s, q);
            (0..9)
                .map(|k| (0..3).map(|c| p[k][c] * w[k][c]).sum::<f64>())
                .sum()
        };
        let g = gaussian_pivots_vjp(mean, log_scale, quat, &w);
        for c in 0..3 {
            let (mut a, mut b) = (mean, mean);
            a[c] += EPS;
            b[c] -= EPS;
            assert_close(
                g.d_mean[c],
                (loss(a, log_scale, quat) - loss(b, log_scale, quat)) / (2.0 * EPS),
                "d_mean",
            );
            let (mut a, mut b) = (log_scale, log_scale);
            a[c] += EPS;
            b[c] -= EPS;
            assert_close(
                g.d_log_scale[c],
                (loss(mean, a, quat) - loss(mean, b, quat)) / (2.0 * EPS),
                "d_log_scale",
            );
        }
        for c in 0..4 {
            let (mut a, mut b) = (quat, quat);
            a[c] += EPS;
            b[c] -= EPS;
            assert_close(
                g.d_quat[c],
                (loss(mean, log_scale, a) - loss(mean, log_scale, b)) / (2.0 * EPS),
                "d_quat",
            );
        }
        // The normalization makes the loss invariant to |q|: the gradient is orthogonal to q.
        let radial: f64 = (0..4).map(|c| g.d_quat[c] * quat[c]).sum();
        assert!(radial.abs() < 1e-10, "dL/dq · q = {radial}");
    }
}

fn sphere_sdf(p: [f64; 3], r: f64) -> f64 {
    (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r
}

fn torus_sdf(p: [f64; 3], big: f64, small: f64) -> f64 {
    let q = (p[0] * p[0] + p[1] * p[1]).sqrt() - big;
    (q * q + p[2] * p[2]).sqrt() - small
}

#[test]
fn grid_tets_are_positive() {
    let g = kuhn_grid(4, 0.5, [0.0; 3], 0.15, 3);
    assert_eq!(g.tets.len(), 4 * 4 * 4 * 6);
    let mut total = 0.0;
    for t in &g.tets {
        let [a, b, c, d] = t.map(|v| g.positions[v as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
        let det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0]);
        assert!(det > 0.0);
        total += det / 6.0;
    }
    // The tets tile the (jittered) cube: the volume of the unjittered cube within the jitter.
    assert!((total - 8.0).abs() < 0.5, "tet volume {total}");
}

fn euler_characteristic(mesh: &TriMesh) -> i64 {
    mesh.positions.len() as i64 - unique_edges(&mesh.faces).len() as i64 + mesh.faces.len() as i64
}

/// Marching tets of `sdf` on a jittered grid with spacing h; checks the topology and returns
/// the mesh, the largest |sdf| at its vertices and the longest grid edge, both in units of h.
fn extract(
    cells: usize,
    h: f64,
    origin: f64,
    sdf: impl Fn([f64; 3]) -> f64,
    flip_half: bool,
) -> (TriMesh, f64, f64) {
    let mut g = kuhn_grid(cells, h, [origin; 3], 0.15, 7);
    if flip_half {
        for (k, t) in g.tets.iter_mut().enumerate() {
            if k % 2 == 0 {
                t.swap(0, 1);
            }
        }
    }
    let f: Vec<f64> = g.positions.iter().map(|&p| sdf(p)).collect();
    let out = marching_tets(&g.positions, &f, &g.tets, &MarchingTetsOptions::default())
        .expect("marching tets");
    let mesh = out.mesh;
    assert_eq!(
        boundary_and_non_manifold_edges(&mesh.faces),
        (0, 0),
        "watertight and edge-manifold"
    );
    assert!(is_closed_and_oriented(&mesh.faces), "consistently oriented");
    assert_eq!(connected_components(mesh.positions.len(), &mesh.faces), 1);
    let err = mesh
        .positions
        .iter()
        .map(|&p| sdf(p).abs())
        .fold(0.0, f64::max)
        / h;
    let longest = g
        .tets
        .iter()
        .flat_map(|t| [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)].map(|(a, b)| (t[a], t[b])))
        .map(|(a, b)| {
            let (p, q) = (g.positions[a as usize], g.positions[b as usize]);
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
        / h;
    (mesh, err, longest)
}

/// Bound on |sdf| at a vertex interpolated on an edge of length L (units of h) crossing a
/// surface whose distance function has second derivative ≤ 1/(ρ − L) along the edge (ρ the
/// smallest radius of curvature): the linear-interpolation error L²/8 · max f''.
fn interpolation_bound(longest: f64, rho: f64) -> f64 {
    longest * longest / (8.0 * (rho - longest))
}

#[test]
fn sphere_is_watertight_outward_and_close() {
    let (h, r) = (0.1, 0.8);
    for flip in [false, true] {
        let (mesh, err, longest) = extract(24, h, -1.2, |p| sphere_sdf(p, r), flip);
        assert_eq!(euler_characteristic(&mesh), 2, "sphere topology");
        let vol = mesh.signed_volume();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        assert!(
            vol > 0.0,
            "outward normals give a positive volume, got {vol}"
        );
        assert!((vol / exact - 1.0).abs() < 0.01, "volume {vol} vs {exact}");
        let bound = interpolation_bound(longest, r / h);
        assert!(
            err < bound,
            "max |sdf| at vertices {err} h, bound {bound} h (edges ≤ {longest} h)"
        );
        eprintln!(
            "sphere (flip {flip}): {} v, {} f, volume ratio {:.5}, max |sdf| {err:.4} h",
            mesh.positions.len(),
            mesh.faces.len(),
            vol / exact
        );
    }
}

#[test]
fn torus_is_watertight_genus_one_and_close() {
    let (h, big, small) = (0.05, 0.6, 0.25);
    let (mesh, err, longest) = extract(40, h, -1.0, |p| torus_sdf(p, big, small), false);
    assert_eq!(euler_characteristic(&mesh), 0, "torus topology");
    let vol = mesh.signed_volume();
    let exact = 2.0 * std::f64::consts::PI.powi(2) * big * small * small;
    assert!((vol / exact - 1.0).abs() < 0.01, "volume {vol} vs {exact}");
    let bound = interpolation_bound(longest, small / h);
    assert!(
        err < bound,
        "max |sdf| at vertices {err} h, bound {bound} h (edges ≤ {longest} h)"
    );
    eprintln!(
        "torus: {} v, {} f, volume ratio {:.5}, max |sdf| {err:.4} h",
        mesh.positions.len(),
        mesh.faces.len(),
        vol / exact
    );
}

#[test]
fn inverted_sdf_flips_orientation() {
    let g = kuhn_grid(10, 0.2, [-1.0; 3], 0.1, 5);
    let f: Vec<f64> = g.positions.iter().map(|&p| -sphere_sdf(p, 0.6)).collect();
    let out = marching_tets(&g.positions, &f, &g.tets, &MarchingTetsOptions::default())
        .expect("marching tets");
    assert!(is_closed_and_oriented(&out.mesh.faces));
    assert!(
        out.mesh.signed_volume() < 0.0,
        "normals point to sdf > 0, here the centre"
    );
}

#[test]
fn marching_tets_vjp_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let g = kuhn_grid(3, 1.0, [0.0; 3], 0.2, 2);
    // SDF values away from zero so that ±EPS never changes which edges cross.
    let sdf: Vec<f64> = (0..g.positions.len())
        .map(|_| {
            let m: f64 = rng.gen_range(0.2..1.0);
            if rng.gen_bool(0.5) {
                m
            } else {
                -m
            }
        })
        .collect();
    let opts = MarchingTetsOptions::default();
    let out = marching_tets(&g.positions, &sdf, &g.tets, &opts).expect("marching tets");
    assert!(out.mesh.positions.len() > 20);
    let w: Vec<[f64; 3]> = (0..out.mesh.positions.len())
        .map(|_| [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    let loss = |pos: &[[f64; 3]], f: &[f64]| -> f64 {
        let o = marching_tets(pos, f, &g.tets, &opts).expect("marching tets");
        assert_eq!(
            o.vertex_edges, out.vertex_edges,
            "topology must not change under a finite difference"
        );
        o.mesh
            .positions
            .iter()
            .zip(&w)
            .map(|(v, w)| v[0] * w[0] + v[1] * w[1] + v[2] * w[2])
            .sum()
    };
    let (d_sdf, d_pos) = marching_tets_vjp(&g.positions, &sdf, &out, &w).expect("vjp");
    for i in 0..sdf.len() {
        let (mut a, mut b) = (sdf.clone(), sdf.clone());
        a[i] += EPS;
        b[i] -= EPS;
        assert_close(
            d_sdf[i],
            (loss(&g.positions, &a) - loss(&g.positions, &b)) / (2.0 * EPS),
            "d_sdf",
        );
        for c in 0..3 {
            let (mut a, mut b) = (g.positions.clone(), g.positions.clone());
            a[i][c] += EPS;
            b[i][c] -= EPS;
            assert_close(
                d_pos[i][c],
                (loss(&a, &sdf) - loss(&b, &sdf)) / (2.0 * EPS),
                "d_position",
            );
        }
    }
}

#[test]
fn edge_filter_drops_long_crossings() {
    let g = kuhn_grid(12, 0.2, [-1.2; 3], 0.15, 9);
    let f: Vec<f64> = g.positions.iter().map(|&p| sphere_sdf(p, 0.7)).collect();
    let all =
        marching_tets(&g.positions, &f, &g.tets, &MarchingTetsOptions::default()).expect("mt");
    let scale = 0.15; // scale_i + scale_j = 0.3: between the axis edge (≈ 0.2) and the diagonals
    let opts = MarchingTetsOptions {
        edge_filter_scales: Some(vec![scale; g.positions.len()]),
    };
    let kept = marching_tets(&g.positions, &f, &g.tets, &opts).expect("mt");
    assert_eq!(
        kept.mesh.faces.len() + kept.filtered_faces,
        all.mesh.faces.len()
    );
    assert!(kept.filtered_faces > 0 && !kept.mesh.faces.is_empty());
    for face in &kept.mesh.faces {
        for &v in face {
            let [i, j] = kept.vertex_edges[v as usize];
            let (a, b) = (g.positions[i as usize], g.positions[j as usize]);
            let l = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            assert!(l <= 2.0 * scale, "kept a face on an edge of length {l}");
        }
    }
    // Every output vertex is used by a kept face.
    let mut used = vec![false; kept.mesh.positions.len()];
    kept.mesh
        .faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    assert!(used.iter().all(|&u| u));
}

#[test]
fn marching_tets_rejects_bad_input() {
    let g = kuhn_grid(1, 1.0, [0.0; 3], 0.0, 0);
    let f = vec![1.0; g.positions.len()];
    assert!(marching_tets(
        &g.positions,
        &f[1..],
        &g.tets,
        &MarchingTetsOptions::default()
    )
    .is_err());
    let mut nan = f.clone();
    nan[0] = f64::NAN;
    assert!(marching_tets(&g.positions, &nan, &g.tets, &MarchingTetsOptions::default()).is_err());
    let bad_tets = vec![[0, 1, 2, 99]];
    assert!(marching_tets(&g.positions, &f, &bad_tets, &MarchingTetsOptions::default()).is_err());
}

/// A small irregular closed mesh: marching tets of a bumpy sphere on a jittered grid.
fn irregular_mesh() -> TriMesh {
    let g = kuhn_grid(5, 0.4, [-1.0; 3], 0.2, 21);
    let f: Vec<f64> = g
        .positions
        .iter()
        .map(|&p| sphere_sdf(p, 0.62) + 0.05 * (5.0 * p[0]).sin() * p[1])
        .collect();
    marching_tets(&g.positions, &f, &g.tets, &MarchingTetsOptions::default())
        .expect("mt")
        .mesh
}

/// An open mesh with boundary: a jittered height field of 5×5 quads.
fn open_patch() -> TriMesh {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let n = 6;
    let mut positions = Vec::new();
    for j in 0..n {
        for i in 0..n {
            positions.push([
                i as f64 + rng.gen_range(-0.2..0.2),
                j as f64 + rng.gen_range(-0.2..0.2),
                rng.gen_range(-0.3..0.3),
            ]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = (i + n * j) as u32;
            faces.push([a, a + 1, a + 1 + n as u32]);
            faces.push([a, a + 1 + n as u32, a + n as u32]);
        }
    }
    TriMesh::new(positions, faces)
}

fn check_gradient(mesh: &TriMesh, f: impl Fn(&[[f64; 3]]) -> LossGrad, what: &str) {
    let base = f(&mesh.positions);
    assert!(
        base.value.is_finite() && base.value > 0.0,
        "{what}: value {}",
        base.value
    );
    for i in 0..mesh.positions.len() {
        for c in 0..3 {
            let (mut a, mut b) = (mesh.positions.clone(), mesh.positions.clone());
            a[i][c] += EPS;
            b[i][c] -= EPS;
            let fd = (f(&a).value - f(&b).value) / (2.0 * EPS);
            // 1e-5: the norm's curvature near small ‖u_i‖ (tiny faces) limits central differences.
            assert_close_tol(
                base.grad[i][c],
                fd,
                1e-5,
                &format!("{what} vertex {i} coord {c}"),
            );
        }
    }
}

#[test]
fn smoother_gradients_match_finite_differences() {
    for mesh in [irregular_mesh(), open_patch()] {
        assert!(mesh.positions.len() >= 36);
        let faces = mesh.faces.clone();
        check_gradient(&mesh, |p| uniform_laplacian(p, &faces), "uniform laplacian");
        check_gradient(&mesh, |p| edge_length_loss(p, &faces), "edge length");
        for k in [0.0, 1.0, 2.0] {
            check_gradient(
                &mesh,
                |p| normal_lowpass(p, &faces, k),
                &format!("normal low-pass k={k}"),
            );
        }
        // Cotangent weights are constants of the gradient (pytorch3d), so differentiate the
        // loss with weights frozen at the base positions.
        let frozen = CotWeights::new(&mesh.positions, &faces);
        for variant in [CotVariant::Cot, CotVariant::CotCurv] {
            check_gradient(&mesh, |p| frozen.loss(variant, p), &format!("{variant:?}"));
            let direct = cot_laplacian(&mesh.positions, &faces, variant);
            assert_eq!(direct, frozen.loss(variant, &mesh.positions));
        }
        let recipe = SmoothingRecipe::default();
        check_gradient(&mesh, |p| recipe.loss(p, &faces), "recipe");
    }
}

#[test]
fn cot_laplacian_matches_hand_values() {
    // Square (0,0),(1,0),(1,1),(0,1) split on the diagonal 0–2; all angles 45° or 90°.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let faces = vec![[0, 1, 2], [0, 2, 3]];
    // Diagonal 0–2: opposite angles 90° twice → w = 0; sides: opposite 45° → w = 1.
    // Vertex 0: neighbours 1 (w 1), 2 (w 0), 3 (w 1): L·v = v1 + v3 = (1,1,0), Σw = 2.
    // cot: ‖(1,1,0)/2 − 0‖ = √2/2. Vertex 1: neighbours 0 (1), 2 (1): (v0+v2)/2 − v1 = (−.5,.5,0).
    let cot = cot_laplacian(&positions, &faces, CotVariant::Cot);
    let expected = (4.0 * (0.5f64).sqrt()) / 4.0; // every vertex has ‖u‖ = √2/2 by symmetry
    assert!(
        (cot.value - expected).abs() < 1e-12,
        "cot {} vs {expected}",
        cot.value
    );
    // cotcurv: u_i = (L·v − Σw·v_i)·0.25/A_i; A_0 = A_2 = 1, A_1 = A_3 = 0.5.
    // vertex 0: (1,1,0)·0.25 → √2/4; vertex 1: ((1,1,0) − 2(1,0,0))·0.5 = (−.5,.5,0) → √2/2.
    let curv = cot_laplacian(&positions, &faces, CotVariant::CotCurv);
    let expected = (2.0 * 2f64.sqrt() / 4.0 + 2.0 * 2f64.sqrt() / 2.0) / 4.0;
    assert!(
        (curv.value - expected).abs() < 1e-12,
        "cotcurv {} vs {expected}",
        curv.value
    );
    // Uniform: vertex 0 neighbours 1, 2, 3 → mean (2/3, 2/3, 0).
    let uni = uniform_laplacian(&positions, &faces);
    let v0 = (2.0f64 * (2.0 / 3.0f64).powi(2)).sqrt();
    let v1 = (0.5f64).sqrt(); // neighbours 0, 2 → mean (0.5, 0.5) − (1, 0)
    assert!((uni.value - (2.0 * v0 + 2.0 * v1) / 4.0).abs() < 1e-12);
}

#[test]
fn recipe_steps_reduce_needles_and_caps_and_stay_on_the_sphere() {
    let (h, r) = (0.1, 0.7);
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let g = kuhn_grid(20, h, [-1.0; 3], 0.15, 13);
    // A noisy SDF, as a learned one is: ±0.2 h.
    let f: Vec<f64> = g
        .positions
        .iter()
        .map(|&p| sphere_sdf(p, r) + rng.gen_range(-0.02..0.02))
        .collect();
    let mut mesh = marching_tets(&g.positions, &f, &g.tets, &MarchingTetsOptions::default())
        .expect("mt")
        .mesh;
    let opts = QualityOptions::default();
    let bad = |m: &TriMesh| {
        let q = quality_report(m, &opts);
        (q.degenerate.needle + q.degenerate.cap + q.degenerate.collinear) as f64
            / q.face_count as f64
    };
    let dist = |m: &TriMesh| -> (f64, f64) {
        let d: Vec<f64> = m
            .positions
            .iter()
            .map(|&p| sphere_sdf(p, r).abs())
            .collect();
        (
            d.iter().sum::<f64>() / d.len() as f64,
            d.iter().cloned().fold(0.0, f64::max),
        )
    };
    let before = bad(&mesh);
    let (mean0, max0) = dist(&mesh);
    let recipe = SmoothingRecipe::default();
    // Gradient descent; the losses are means, so the step is scaled by the vertex count. The
    // normal term's gradient grows like 1/edge on tiny faces, so each vertex's move is clipped
    // to 0.02 h (training uses Adam, which bounds per-parameter steps the same way).
    let step =
        0.02 * h * mesh.positions.len() as f64 / (recipe.uniform_laplacian + recipe.edge_length);
    let max_move = 0.02 * h;
    for _ in 0..20 {
        let lg = recipe.loss(&mesh.positions, &mesh.faces);
        for (p, g) in mesh.positions.iter_mut().zip(&lg.grad) {
            let d = g.map(|c| -step * c);
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let k = if l > max_move { max_move / l } else { 1.0 };
            for c in 0..3 {
                p[c] += k * d[c];
            }
        }
    }
    let after = bad(&mesh);
    let (mean1, max1) = dist(&mesh);
    eprintln!("needle+cap+collinear fraction {before:.4} → {after:.4}; mean |sdf| {:.4} → {:.4} h, max {:.4} → {:.4} h",
        mean0 / h, mean1 / h, max0 / h, max1 / h);
    assert!(
        before > 0.01,
        "the noisy mesh has degenerate faces to remove ({before})"
    );
    assert!(
        after < 0.5 * before,
        "degenerate fraction {before} → {after}"
    );
    assert!(
        mean1 < 0.15 * h && max1 < max0 + 0.2 * h,
        "vertices left the sphere: mean {mean1}, max {max1}"
    );
}

#[test]
fn uniform_laplacian_zero_norm_has_zero_subgradient() {
    // A flat regular grid: interior vertices sit at their neighbours' mean (u_i = 0).
    let n = 5;
    let positions: Vec<[f64; 3]> = (0..n * n)
        .map(|k| [(k % n) as f64, (k / n) as f64, 0.0])
        .collect();
    let mut faces = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = (i + n * j) as u32;
            let (b, c, d) = (a + 1, a + 1 + n as u32, a + n as u32);
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    let lg = uniform_laplacian(&positions, &faces);
    assert!(
        lg.value > 0.0,
        "boundary vertices are off their neighbours' mean"
    );
    assert!(lg.grad.iter().flatten().all(|g| g.is_finite()));
    // Only the boundary terms act, and they act in the plane.
    assert!(lg.grad.iter().all(|g| g[2] == 0.0));
}

#[test]
fn gaussians_to_mesh_chain_matches_finite_differences() {
    // Gaussians → pivots → marching tets (fixed tets and SDF) → L = Σ w·v; the chained VJPs
    // give dL/dμ, dL/dlog s, dL/dq.
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let n_g = 6;
    let means: Vec<[f64; 3]> = (0..n_g)
        .map(|_| [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    let log_scales: Vec<[f64; 3]> = (0..n_g)
        .map(|_| [0, 1, 2].map(|_| rng.gen_range(-2.0..-1.0)))
        .collect();
    let quats: Vec<[f64; 4]> = (0..n_g)
        .map(|_| [0, 1, 2, 3].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    let n_p = 9 * n_g;
    let sdf: Vec<f64> = (0..n_p)
        .map(|k| {
            if k % 3 == 0 {
                0.5
            } else {
                -0.3 - 0.1 * (k % 5) as f64
            }
        })
        .collect();
    let tets: Vec<[u32; 4]> = (0..40)
        .map(|_| {
            let mut t = [0u32; 4];
            for k in 0..4 {
                loop {
                    let v = rng.gen_range(0..n_p as u32);
                    if !t[..k].contains(&v) {
                        t[k] = v;
                        break;
                    }
                }
            }
            t
        })
        .collect();
    let pivots_of = |m: &[[f64; 3]], s: &[[f64; 3]], q: &[[f64; 4]]| -> Vec<[f64; 3]> {
        (0..n_g)
            .flat_map(|g| gaussian_pivots(m[g], s[g], q[g]))
            .collect()
    };
    let opts = MarchingTetsOptions::default();
    let p0 = pivots_of(&means, &log_scales, &quats);
    let out = marching_tets(&p0, &sdf, &tets, &opts).expect("mt");
    assert!(out.mesh.positions.len() > 10);
    let w: Vec<[f64; 3]> = (0..out.mesh.positions.len())
        .map(|_| [0, 1, 2].map(|_| rng.gen_range(-1.0..1.0)))
        .collect();
    // Weights keyed by the crossed edge: a perturbation may flip a near-flat random tet, which
    // reorders vertex creation but not the vertices themselves.
    let w_of_edge: std::collections::HashMap<[u32; 2], [f64; 3]> = out
        .vertex_edges
        .iter()
        .cloned()
        .zip(w.iter().cloned())
        .collect();
    let loss = |m: &[[f64; 3]], s: &[[f64; 3]], q: &[[f64; 4]]| -> f64 {
        let o = marching_tets(&pivots_of(m, s, q), &sdf, &tets, &opts).expect("mt");
        assert_eq!(o.vertex_edges.len(), out.vertex_edges.len());
        o.mesh
            .positions
            .iter()
            .zip(&o.vertex_edges)
            .map(|(v, e)| {
                let w = w_of_edge[e];
                v[0] * w[0] + v[1] * w[1] + v[2] * w[2]
            })
            .sum()
    };
    let (_, d_pivots) = marching_tets_vjp(&p0, &sdf, &out, &w).expect("vjp");
    for g in 0..n_g {
        let dp: [[f64; 3]; 9] = std::array::from_fn(|k| d_pivots[9 * g + k]);
        let grads = gaussian_pivots_vjp(means[g], log_scales[g], quats[g], &dp);
        for c in 0..3 {
            let (mut a, mut b) = (means.clone(), means.clone());
            a[g][c] += EPS;
            b[g][c] -= EPS;
            let fd = (loss(&a, &log_scales, &quats) - loss(&b, &log_scales, &quats)) / (2.0 * EPS);
            assert_close(grads.d_mean[c], fd, "chain d_mean");
            let (mut a, mut b) = (log_scales.clone(), log_scales.clone());
            a[g][c] += EPS;
            b[g][c] -= EPS;
            let fd = (loss(&means, &a, &quats) - loss(&means, &b, &quats)) / (2.0 * EPS);
            assert_close(grads.d_log_scale[c], fd, "chain d_log_scale");
        }
        for c in 0..4 {
            let (mut a, mut b) = (quats.clone(), quats.clone());
            a[g][c] += EPS;
            b[g][c] -= EPS;
            let fd = (loss(&means, &log_scales, &a) - loss(&means, &log_scales, &b)) / (2.0 * EPS);
            assert_close(grads.d_quat[c], fd, "chain d_quat");
        }
    }
}
