//! Global rotations from relative rotations (SPEC §2.2, GLOMAP's defaults): a maximum spanning
//! tree initializes them, an L1 stage and then IRLS with Geman–McClure weights refine them, edges
//! with a large residual are dropped, and the largest remaining component is solved again.
//!
//! Linearization: with `R_i = cam_i_from_world` updated as `R_i ← R_i·exp(δ_i)`, the edge error
//! `E_ij = R_jᵀ·R_ij·R_i` (identity when consistent) moves to first order as
//! `log E_ij + δ_i − δ_j`. The least-squares system for δ is then the weighted graph Laplacian,
//! the same for each of the three axes: one sparse Cholesky factorization serves all three.

use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use nalgebra_sparse::{factorization::CscCholesky, CooMatrix, CscMatrix};
use petgraph::unionfind::UnionFind;

/// One edge of the view graph: the relative rotation of image `j` with respect to image `i`.
#[derive(Clone, Copy, Debug)]
pub struct RelativeRotation {
    pub i: usize,
    pub j: usize,
    /// `cam_j_from_cam_i = R_j · R_iᵀ`.
    pub cam_j_from_cam_i: UnitQuaternion<f64>,
    /// Spanning-tree weight (GLOMAP: the number of inlier matches).
    pub weight: f64,
}

#[derive(Clone, Debug)]
pub struct RotationAveragingOptions {
    /// Outer iterations of the L1 stage (GLOMAP: 5). Each is one reweighted solve with weights
    /// 1/‖e‖, which minimizes Σ‖e‖ (an L1 norm over edges) at its fixed point.
    pub l1_iterations: usize,
    /// Iteration cap of the Geman–McClure IRLS (GLOMAP: 100).
    pub irls_max_iterations: usize,
    /// σ of the Geman–McClure weights w = σ²/(e² + σ²)², in degrees (GLOMAP: 5°).
    pub geman_mcclure_sigma_deg: f64,
    /// IRLS stops when the mean update norm is below this, in radians (GLOMAP: 1e-3).
    pub step_tolerance: f64,
    /// Edges whose residual exceeds this are dropped before the second round, in degrees (GLOMAP: 10°).
    pub max_edge_error_deg: f64,
}

impl Default for RotationAveragingOptions {
    fn default() -> Self {
        RotationAveragingOptions {
            l1_iterations: 5,
            irls_max_iterations: 100,
            geman_mcclure_sigma_deg: 5.0,
            step_tolerance: 1e-3,
            max_edge_error_deg: 10.0,
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RotationAveragingError {
    #[error("the view graph has no edges: no image pair has a usable relative pose")]
    EmptyViewGraph,
    #[error("edge {index} names image {image} but there are only {num_images} images")]
    ImageOutOfRange {
        index: usize,
        image: usize,
        num_images: usize,
    },
    #[error("the rotation system is singular (sparse Cholesky failed): {0}")]
    Singular(String),
}

#[derive(Clone, Debug)]
pub struct RotationAveragingResult {
    /// `cam_from_world` per image; `None` for images outside the solved component.
    pub cams_from_world: Vec<Option<UnitQuaternion<f64>>>,
    /// Per input edge: kept in the final solve.
    pub edge_kept: Vec<bool>,
    /// Per input edge: final residual angle in degrees (∞ for edges outside the component).
    pub edge_error_deg: Vec<f64>,
    /// IRLS iterations of the two rounds.
    pub iterations: [usize; 2],
}

/// Images of the largest connected component of the kept edges (ties: the smallest image index).
fn largest_component(num_images: usize, edges: &[RelativeRotation], kept: &[bool]) -> Vec<bool> {
    let mut sets = UnionFind::<usize>::new(num_images);
    let mut touched = vec![false; num_images];
    for (e, _) in edges.iter().zip(kept).filter(|(_, &k)| k) {
        sets.union(e.i, e.j);
        touched[e.i] = true;
        touched[e.j] = true;
    }
    let mut sizes = vec![0usize; num_images];
    for image in (0..num_images).filter(|&i| touched[i]) {
        sizes[sets.find(image)] += 1;
    }
    let best = (0..num_images).max_by_key(|&r| (sizes[r], std::cmp::Reverse(r)));
    (0..num_images)
        .map(|i| touched[i] && Some(sets.find(i)) == best)
        .collect()
}

/// Maximum spanning tree (Kruskal on descending weight) over the component, rotations chained
/// from its root (the image with the most total edge weight).
fn spanning_tree_init(
    num_images: usize,
    edges: &[RelativeRotation],
    active: &[bool],
    in_component: &[bool],
) -> (Vec<UnitQuaternion<f64>>, usize) {
    let mut order: Vec<usize> = (0..edges.len()).filter(|&e| active[e]).collect();
    order.sort_by(|&a, &b| edges[b].weight.total_cmp(&edges[a].weight));
    let mut sets = UnionFind::<usize>::new(num_images);
    let mut tree: Vec<Vec<(usize, usize)>> = vec![Vec::new(); num_images];
    for e in order {
        let edge = &edges[e];
        if sets.union(edge.i, edge.j) {
            tree[edge.i].push((edge.j, e));
            tree[edge.j].push((edge.i, e));
        }
    }
    let mut strength = vec![0.0; num_images];
    for (edge, _) in edges.iter().zip(active).filter(|(_, &a)| a) {
        strength[edge.i] += edge.weight;
        strength[edge.j] += edge.weight;
    }
    let root = (0..num_images)
        .filter(|&i| in_component[i])
        .max_by(|&a, &b| strength[a].total_cmp(&strength[b]).then(b.cmp(&a)))
        .unwrap_or(0);

    let mut rotations = vec![UnitQuaternion::identity(); num_images];
    let mut visited = vec![false; num_images];
    let mut stack = vec![root];
    visited[root] = true;
    while let Some(node) = stack.pop() {
        for &(next, e) in &tree[node] {
            if visited[next] {
                continue;
            }
            let edge = &edges[e];
            // R_j = R_ij·R_i, or R_i = R_ijᵀ·R_j walking the edge backwards.
            rotations[next] = if edge.i == node {
                edge.cam_j_from_cam_i * rotations[node]
            } else {
                edge.cam_j_from_cam_i.inverse() * rotations[node]
            };
            visited[next] = true;
            stack.push(next);
        }
    }
    (rotations, root)
}

/// `log(R_jᵀ·R_ij·R_i)` as a rotation vector (radians).
fn edge_residual(rotations: &[UnitQuaternion<f64>], edge: &RelativeRotation) -> Vector3<f64> {
    (rotations[edge.j].inverse() * edge.cam_j_from_cam_i * rotations[edge.i]).scaled_axis()
}

/// One weighted least-squares update of all rotations but the root's; returns the mean step norm.
fn weighted_step(
    rotations: &mut [UnitQuaternion<f64>],
    edges: &[RelativeRotation],
    active: &[bool],
    variable: &[Option<usize>],
    weight_of: impl Fn(f64) -> f64,
) -> Result<f64, RotationAveragingError> {
    let n = variable.iter().flatten().count();
    if n == 0 {
        return Ok(0.0);
    }
    let mut laplacian = CooMatrix::<f64>::new(n, n);
    let mut rhs = DMatrix::<f64>::zeros(n, 3);
    // A tiny ridge keeps the factorization alive if a weight underflows; it does not bias the
    // solution measurably (1e-12 against weights of order 1/σ² ≈ 130).
    for k in 0..n {
        laplacian.push(k, k, 1e-12);
    }
    for (edge, _) in edges.iter().zip(active).filter(|(_, &a)| a) {
        let residual = edge_residual(rotations, edge);
        let w = weight_of(residual.norm());
        let (vi, vj) = (variable[edge.i], variable[edge.j]);
        for (v, sign) in [(vi, -1.0), (vj, 1.0)] {
            if let Some(v) = v {
                laplacian.push(v, v, w);
                for axis in 0..3 {
                    rhs[(v, axis)] += sign * w * residual[axis];
                }
            }
        }
        if let (Some(vi), Some(vj)) = (vi, vj) {
            laplacian.push(vi, vj, -w);
            laplacian.push(vj, vi, -w);
        }
    }
    let csc = CscMatrix::from(&laplacian);
    let cholesky =
        CscCholesky::factor(&csc).map_err(|e| RotationAveragingError::Singular(e.to_string()))?;
    let steps = cholesky.solve(&rhs);
    let mut total = 0.0;
    for (image, v) in variable.iter().enumerate() {
        if let Some(v) = *v {
            let delta = Vector3::new(steps[(v, 0)], steps[(v, 1)], steps[(v, 2)]);
            rotations[image] *= UnitQuaternion::from_scaled_axis(delta);
            total += delta.norm();
        }
    }
    Ok(total / n as f64)
}

/// L1 stage then Geman–McClure IRLS on the active edges; returns the IRLS iteration count.
fn refine(
    rotations: &mut [UnitQuaternion<f64>],
    edges: &[RelativeRotation],
    active: &[bool],
    in_component: &[bool],
    root: usize,
    options: &RotationAveragingOptions,
) -> Result<usize, RotationAveragingError> {
    let mut next = 0;
    let variable: Vec<Option<usize>> = (0..rotations.len())
        .map(|i| {
            (in_component[i] && i != root).then(|| {
                next += 1;
                next - 1
            })
        })
        .collect();
    // 1/‖e‖ weights, floored so exact edges do not dominate: 1e-4 rad ≈ 0.006°.
    for _ in 0..options.l1_iterations {
        weighted_step(rotations, edges, active, &variable, |e| 1.0 / e.max(1e-4))?;
    }
    let sigma = options.geman_mcclure_sigma_deg.to_radians();
    let sigma2 = sigma * sigma;
    let mut iterations = 0;
    while iterations < options.irls_max_iterations {
        iterations += 1;
        let mean_step = weighted_step(rotations, edges, active, &variable, |e| {
            sigma2 / (e * e + sigma2).powi(2)
        })?;
        if mean_step < options.step_tolerance {
            break;
        }
    }
    Ok(iterations)
}

/// Global rotations of the largest well-connected component of the view graph.
pub fn average_rotations(
    num_images: usize,
    edges: &[RelativeRotation],
    options: &RotationAveragingOptions,
) -> Result<RotationAveragingResult, RotationAveragingError> {
    for (index, edge) in edges.iter().enumerate() {
        for image in [edge.i, edge.j] {
            if image >= num_images {
                return Err(RotationAveragingError::ImageOutOfRange {
                    index,
                    image,
                    num_images,
                });
            }
        }
    }
    let mut active: Vec<bool> = edges.iter().map(|e| e.i != e.j).collect();
    if !active.iter().any(|&a| a) {
        return Err(RotationAveragingError::EmptyViewGraph);
    }
    let mut in_component = largest_component(num_images, edges, &active);
    for (a, e) in active.iter_mut().zip(edges) {
        *a &= in_component[e.i] && in_component[e.j];
    }
    let (mut rotations, root) = spanning_tree_init(num_images, edges, &active, &in_component);
    let first = refine(&mut rotations, edges, &active, &in_component, root, options)?;

    // Round two: without the edges that disagree with the first solution.
    let max_error = options.max_edge_error_deg.to_radians();
    for (a, e) in active.iter_mut().zip(edges) {
        *a &= edge_residual(&rotations, e).norm() <= max_error;
    }
    in_component = largest_component(num_images, edges, &active);
    for (a, e) in active.iter_mut().zip(edges) {
        *a &= in_component[e.i] && in_component[e.j];
    }
    // The root may have left the component: re-anchor on the strongest remaining image.
    let root = if in_component[root] {
        root
    } else {
        spanning_tree_init(num_images, edges, &active, &in_component).1
    };
    let second = refine(&mut rotations, edges, &active, &in_component, root, options)?;

    let edge_error_deg = edges
        .iter()
        .map(|e| {
            if in_component[e.i] && in_component[e.j] {
                edge_residual(&rotations, e).norm().to_degrees()
            } else {
                f64::INFINITY
            }
        })
        .collect();
    Ok(RotationAveragingResult {
        cams_from_world: (0..num_images)
            .map(|i| in_component[i].then_some(rotations[i]))
            .collect(),
        edge_kept: active,
        edge_error_deg,
        iterations: [first, second],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rotation(rng: &mut ChaCha8Rng, max_angle: f64) -> UnitQuaternion<f64> {
        let axis = Vector3::new(
            rng.gen::<f64>() - 0.5,
            rng.gen::<f64>() - 0.5,
            rng.gen::<f64>() - 0.5,
        );
        UnitQuaternion::from_scaled_axis(axis.normalize() * rng.gen_range(0.0..max_angle))
    }

    /// Errors after the best common world rotation (chordal mean of R_gtᵀ·R_est).
    fn aligned_errors_deg(
        truth: &[UnitQuaternion<f64>],
        estimate: &[Option<UnitQuaternion<f64>>],
    ) -> Vec<f64> {
        let mut sum = Matrix3::zeros();
        for (t, e) in truth.iter().zip(estimate) {
            if let Some(e) = e {
                sum += (t.inverse() * e).to_rotation_matrix().into_inner();
            }
        }
        let world = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&sum));
        truth
            .iter()
            .zip(estimate)
            .filter_map(|(t, e)| e.map(|e| (t * world).angle_to(&e).to_degrees()))
            .collect()
    }

    #[test]
    fn recovers_rotations_from_noisy_edges_with_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 40;
        let truth: Vec<_> = (0..n)
            .map(|_| random_rotation(&mut rng, std::f64::consts::PI))
            .collect();
        let mut edges = Vec::new();
        let mut outlier = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if rng.gen::<f64>() > 0.3 {
                    continue;
                }
                let is_outlier = rng.gen::<f64>() < 0.2;
                let relative = if is_outlier {
                    random_rotation(&mut rng, std::f64::consts::PI)
                } else {
                    random_rotation(&mut rng, 0.5f64.to_radians()) * truth[j] * truth[i].inverse()
                };
                edges.push(RelativeRotation {
                    i,
                    j,
                    cam_j_from_cam_i: relative,
                    weight: if is_outlier { 50.0 } else { 100.0 },
                });
                outlier.push(is_outlier);
            }
        }
        let result = average_rotations(n, &edges, &RotationAveragingOptions::default()).unwrap();
        assert!(result.cams_from_world.iter().all(Option::is_some));
        let errors = aligned_errors_deg(&truth, &result.cams_from_world);
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let max = errors.iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "rotation averaging: mean {mean:.4}°, max {max:.4}°, iterations {:?}",
            result.iterations
        );
        assert!(mean < 0.2 && max < 0.6, "mean {mean}°, max {max}°");
        let dropped_outliers = outlier
            .iter()
            .zip(&result.edge_kept)
            .filter(|(&o, &k)| o && !k)
            .count();
        let dropped_inliers = outlier
            .iter()
            .zip(&result.edge_kept)
            .filter(|(&o, &k)| !o && !k)
            .count();
        let outliers = outlier.iter().filter(|&&o| o).count();
        assert!(
            dropped_outliers * 10 >= outliers * 9,
            "{dropped_outliers} of {outliers} outliers dropped"
        );
        assert_eq!(dropped_inliers, 0);
    }

    #[test]
    fn keeps_the_largest_component_and_reports_empty_graphs() {
        let q = UnitQuaternion::identity();
        let edge = |i, j| RelativeRotation {
            i,
            j,
            cam_j_from_cam_i: q,
            weight: 1.0,
        };
        let edges = [edge(0, 1), edge(1, 2), edge(3, 4)];
        let result = average_rotations(6, &edges, &RotationAveragingOptions::default()).unwrap();
        let solved: Vec<bool> = result.cams_from_world.iter().map(Option::is_some).collect();
        assert_eq!(solved, [true, true, true, false, false, false]);
        assert_eq!(result.edge_kept, [true, true, false]);
        assert_eq!(
            average_rotations(3, &[], &RotationAveragingOptions::default()).unwrap_err(),
            RotationAveragingError::EmptyViewGraph
        );
        assert!(matches!(
            average_rotations(2, &[edge(0, 5)], &RotationAveragingOptions::default()),
            Err(RotationAveragingError::ImageOutOfRange { image: 5, .. })
        ));
    }
}
