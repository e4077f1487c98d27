//! Global positioning (GLOMAP, SPEC §2.4): with rotations known, find camera centres c_i and points
//! X_j from world bearings v_ij by minimising ρ(‖v_ij − s_ij·(X_j − c_i)‖²) with one scale
//! s_ij ≥ 1e-5 per observation.

use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::solver::{
    projected_bearing_scale, LinearSolver, Loss, Problem, SolverError, SolverOptions, SolverSummary,
};

/// One observation: image `image` sees point `point` along the unit world bearing `bearing_world`
/// (v = Rᵀ·normalize(K⁻¹x); normalized again here).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BearingObservation {
    pub image: usize,
    pub point: usize,
    pub bearing_world: Vector3<f64>,
}

/// Options for [`global_positioning`].
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalPositioningOptions {
    /// Default Huber δ = 0.1 (GLOMAP `GlobalPositionerOptions.thres_loss_function`, SPEC §2.4).
    pub loss: Loss,
    /// Lower bound on every scale; default 1e-5 (SPEC §2.4).
    pub min_scale: f64,
    /// Fix the first observation's scale at its initial value 1 to hold the scale gauge; default
    /// true (SPEC §2.4). The translation gauge stays free (LM damping keeps it still).
    pub fix_first_scale: bool,
    /// Default: ≤ 100 iterations (SPEC §2.4), function tolerance 1e-5 (GLOMAP
    /// `OptimizationBaseOptions`), and SPARSE_NORMAL_CHOLESKY where GLOMAP uses SPARSE_SCHUR
    /// (*chosen*: the one-value scale blocks make Ceres' Schur elimination mostly bookkeeping;
    /// CHOLMOD on the whole normal equations gave identical poses on lund, chair and (within
    /// 0.03°) sacre-coeur in about 0.75× the time).
    ///
    /// `solver.bisection_line_search` stays false (Ceres' CUBIC, as GLOMAP). Measured (release,
    /// 2026-12-13, sfm_speed `gpbisect`): lund's positioning 1.73 → 1.41 s (still 101 iterations,
    /// poses within 0.03°), nerf-chair unchanged, but on sacre-coeur a different trajectory
    /// (36 instead of 31 iterations, poses 2.0° apart, 641 instead of 645 points, a final bundle
    /// adjustment of 26 instead of 10 iterations) and no gain overall.
    pub solver: SolverOptions,
    /// Minimize the scales out of the problem instead of carrying one parameter per observation
    /// (variable projection: each term becomes ρ(‖v − s*·(X − c)‖²) with s* its best scale ≥
    /// `min_scale`, [`Problem::add_projected_bearing`]; the first observation keeps its fixed
    /// scale 1 as the gauge). The objective over centres and points is the same function as
    /// GLOMAP's, so are its minima; the problem loses its bounds (Ceres' bounded trust region
    /// adds a line search with 1–2 extra Jacobian evaluations per iteration) and its thousands of
    /// one-value blocks (points and centres are all 3-blocks: a fixed-size Schur eliminator on a
    /// camera-sized reduced system). *Chosen*: false, as GLOMAP. Measured (release, 2026-12-13):
    /// an iteration costs half (lund 17 → 7.7 ms), but from the random start the trajectory is
    /// another: on lund it stalled at cost 7.5 (GLOMAP's form reaches 0.057) and the model moved
    /// 1.4° with 1,290 instead of 1,415 points; on sacre-coeur 8° from COLMAP instead of 7°.
    pub eliminate_scales: bool,
    /// Start every free scale at 1/‖X_j − c_i‖ of the starting positions (clamped to
    /// `min_scale`) instead of 1. Default false (GLOMAP starts all at 1, which suits its random
    /// start); the mapper sets it with a [`linear_positions`] start, whose ray lengths are known.
    pub scales_from_start: bool,
    /// Linear solver with `eliminate_scales` (replaces `solver.linear_solver`); default
    /// SPARSE_SCHUR (the mapper uses DENSE_SCHUR up to `SfmOptions::dense_schur_max_images`).
    pub eliminated_linear_solver: LinearSolver,
}

impl Default for GlobalPositioningOptions {
    fn default() -> Self {
        GlobalPositioningOptions {
            loss: Loss::Huber(0.1),
            min_scale: 1e-5,
            fix_first_scale: true,
            solver: SolverOptions {
                linear_solver: LinearSolver::SparseNormalCholesky,
                function_tolerance: 1e-5,
                ..SolverOptions::default()
            },
            eliminate_scales: false,
            scales_from_start: false,
            eliminated_linear_solver: LinearSolver::SparseSchur,
        }
    }
}

/// What [`global_positioning`] returns besides the refined centres and points.
#[derive(Clone, Debug, PartialEq)]
pub struct GlobalPositioningOutput {
    /// s_ij per observation, in the order of the observations.
    pub scales: Vec<f64>,
    pub summary: SolverSummary,
}

/// `count` positions uniform in [−half_extent, half_extent]³ from a seeded ChaCha8 stream: GLOMAP's
/// random initialization (half_extent 100, SPEC §2.4).
pub fn random_positions(count: usize, half_extent: f64, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| Vector3::from_fn(|_, _| rng.gen_range(-half_extent..=half_extent)))
        .collect()
}

/// (centres, points) from [`linear_positions`].
pub type LinearStart = (Vec<Vector3<f64>>, Vec<Vector3<f64>>);

/// One observation of a point: image, I − v·vᵀ, unit bearing v.
type Ray = (usize, Matrix3<f64>, Vector3<f64>);

/// Centres and points that satisfy the observations' bearings linearly: the minimiser of
/// Σ ‖(I − v·vᵀ)(X_j − c_i)‖² (the squared distance of X_j from the ray of c_i along the unit
/// bearing v) over centred centres of unit norm, with the points eliminated (X_j is the
/// least-squares meeting point of its rays, a 3×3 solve), so the reduced 3n × 3n system's
/// smallest eigenvector gives the centres. Its sign is the one that puts most points in front of
/// their cameras, and the result is scaled so that the first observation's ray has length 1
/// (the positioning gauge fixes that observation's scale at 1).
///
/// A start for [`global_positioning`] that is already near its minimum, where GLOMAP draws
/// random positions. None when the system does not determine the centres: fewer than two
/// centres, a view graph that the points split in parts (a second near-zero eigenvalue), or a
/// solution with fewer than `min_front_fraction` of the observations in front.
pub fn linear_positions(
    num_centres: usize,
    num_points: usize,
    observations: &[BearingObservation],
    min_front_fraction: f64,
) -> Option<LinearStart> {
    if num_centres < 2 {
        return None;
    }
    let mut by_point: Vec<Vec<Ray>> = vec![Vec::new(); num_points];
    for obs in observations {
        let norm = obs.bearing_world.norm();
        if obs.image >= num_centres || obs.point >= num_points || !(norm > 0.0 && norm.is_finite())
        {
            return None;
        }
        let v = obs.bearing_world / norm;
        by_point[obs.point].push((obs.image, Matrix3::identity() - v * v.transpose(), v));
    }
    let n = 3 * num_centres;
    let mut m = DMatrix::<f64>::zeros(n, n);
    let mut point_inverse: Vec<Option<Matrix3<f64>>> = vec![None; num_points];
    for (j, rays) in by_point.iter().enumerate() {
        if rays.len() < 2 {
            continue;
        }
        let a: Matrix3<f64> = rays.iter().map(|r| r.1).sum();
        // Rays that are (nearly) parallel do not locate the point.
        let eigen = a.symmetric_eigenvalues();
        if eigen.min() < 1e-6 * eigen.max() {
            continue;
        }
        let Some(a_inv) = a.try_inverse() else {
            continue;
        };
        point_inverse[j] = Some(a_inv);
        for (i, p, _) in rays {
            let mut block = m.fixed_view_mut::<3, 3>(3 * i, 3 * i);
            block += p;
        }
        for (i, pi, _) in rays {
            let left = pi * a_inv;
            for (k, pk, _) in rays {
                let mut block = m.fixed_view_mut::<3, 3>(3 * i, 3 * k);
                block -= left * pk;
            }
        }
    }
    // Lift the three translations (all centres moved together) out of the way of the smallest
    // eigenvalue.
    let penalty = m.trace() + 1.0;
    for i in 0..num_centres {
        for k in 0..num_centres {
            for a in 0..3 {
                m[(3 * i + a, 3 * k + a)] += penalty / num_centres as f64;
            }
        }
    }
    let eigen = SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let (first, second) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    if !(second > 1e-8 * penalty && first < 0.5 * second) {
        return None;
    }
    let vector = eigen.eigenvectors.column(order[0]);
    let mut centres: Vec<Vector3<f64>> = (0..num_centres)
        .map(|i| Vector3::new(vector[3 * i], vector[3 * i + 1], vector[3 * i + 2]))
        .collect();
    let meet = |centres: &[Vector3<f64>], j: usize| -> Option<Vector3<f64>> {
        let a_inv = point_inverse[j]?;
        let b: Vector3<f64> = by_point[j].iter().map(|(i, p, _)| p * centres[*i]).sum();
        Some(a_inv * b)
    };
    let mut points: Vec<Option<Vector3<f64>>> =
        (0..num_points).map(|j| meet(&centres, j)).collect();
    let (mut front, mut counted) = (0usize, 0usize);
    for (j, rays) in by_point.iter().enumerate() {
        let Some(x) = points[j] else { continue };
        for (i, _, v) in rays {
            counted += 1;
            if (x - centres[*i]).dot(v) > 0.0 {
                front += 1;
            }
        }
    }
    if counted == 0 {
        return None;
    }
    let mut sign = 1.0;
    if 2 * front < counted {
        sign = -1.0;
        front = counted - front;
    }
    if (front as f64) < min_front_fraction * counted as f64 {
        return None;
    }
    // Gauge: the first observation's ray has length 1 (or, if that point is undetermined or on
    // its camera, the median ray).
    let mut lengths: Vec<f64> = observations
        .iter()
        .filter_map(|o| points[o.point].map(|x| (x - centres[o.image]).norm()))
        .collect();
    lengths.sort_by(f64::total_cmp);
    let median = lengths[lengths.len() / 2];
    let first_length = observations
        .first()
        .and_then(|o| points[o.point].map(|x| (x - centres[o.image]).norm()))
        .filter(|&l| l > 1e-3 * median)
        .unwrap_or(median);
    if !(first_length.is_finite() && first_length > 0.0) {
        return None;
    }
    let factor = sign / first_length;
    for c in &mut centres {
        *c *= factor;
    }
    for p in points.iter_mut().flatten() {
        *p *= factor;
    }
    // Points the rays do not locate start one unit along their first ray.
    let points = points
        .iter()
        .enumerate()
        .map(|(j, p)| match (p, by_point[j].first()) {
            (Some(x), _) => *x,
            (None, Some((i, _, v))) => centres[*i] + v,
            (None, None) => Vector3::zeros(),
        })
        .collect();
    Some((centres, points))
}

/// Refines `centres_world` and `points_world` in place (written only when the solution is usable).
pub fn global_positioning(
    centres_world: &mut [Vector3<f64>],
    points_world: &mut [Vector3<f64>],
    observations: &[BearingObservation],
    options: &GlobalPositioningOptions,
) -> Result<GlobalPositioningOutput, SolverError> {
    if !(options.min_scale.is_finite() && options.min_scale >= 0.0) {
        return Err(SolverError::InvalidInput(format!(
            "min_scale must be finite and ≥ 0, got {}",
            options.min_scale
        )));
    }
    let mut problem = Problem::new();
    let centre_blocks = centres_world
        .iter()
        .map(|c| problem.add_block(c.as_slice()))
        .collect::<Result<Vec<_>, _>>()?;
    let point_blocks = points_world
        .iter()
        .map(|p| problem.add_block(p.as_slice()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut scale_blocks = Vec::with_capacity(observations.len());
    let mut unit_bearings = Vec::with_capacity(observations.len());
    for (k, obs) in observations.iter().enumerate() {
        let centre = *centre_blocks.get(obs.image).ok_or_else(|| {
            SolverError::InvalidInput(format!(
                "observation {k} refers to image {}, but there are {} centres",
                obs.image,
                centre_blocks.len()
            ))
        })?;
        let point = *point_blocks.get(obs.point).ok_or_else(|| {
            SolverError::InvalidInput(format!(
                "observation {k} refers to point {}, but there are {} points",
                obs.point,
                point_blocks.len()
            ))
        })?;
        let norm = obs.bearing_world.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(SolverError::InvalidInput(format!(
                "observation {k} has bearing {:?}, which cannot be normalized",
                obs.bearing_world
            )));
        }
        let bearing = obs.bearing_world / norm;
        unit_bearings.push(bearing);
        let gauge = k == 0 && options.fix_first_scale;
        if options.eliminate_scales && !gauge {
            problem.add_projected_bearing(
                centre,
                point,
                bearing,
                options.min_scale,
                options.loss,
            )?;
            continue;
        }
        let start_scale = if options.scales_from_start && !gauge {
            let length = (points_world[obs.point] - centres_world[obs.image]).norm();
            if length.is_finite() && length > 0.0 {
                (1.0 / length).max(options.min_scale)
            } else {
                1.0
            }
        } else {
            1.0
        };
        let scale = problem.add_block(&[start_scale])?;
        if gauge {
            problem.set_constant(scale, true)?;
        } else {
            problem.set_lower_bound(scale, 0, options.min_scale)?;
        }
        problem.add_bearing(centre, point, scale, bearing, options.loss)?;
        scale_blocks.push((k, scale));
    }

    let mut solver = options.solver.clone();
    if options.eliminate_scales {
        solver.linear_solver = options.eliminated_linear_solver;
    }
    let summary = problem.solve(&solver)?;
    let mut scales = vec![f64::NAN; observations.len()];
    for &(k, block) in &scale_blocks {
        scales[k] = problem.values(block)?[0];
    }
    if options.eliminate_scales {
        for (k, obs) in observations.iter().enumerate() {
            if scales[k].is_nan() {
                let c = Vector3::from_column_slice(&problem.values(centre_blocks[obs.image])?);
                let x = Vector3::from_column_slice(&problem.values(point_blocks[obs.point])?);
                scales[k] = projected_bearing_scale(&c, &x, &unit_bearings[k], options.min_scale)?;
            }
        }
    }
    if summary.usable {
        for (c, &block) in centres_world.iter_mut().zip(&centre_blocks) {
            *c = Vector3::from_column_slice(&problem.values(block)?);
        }
        for (p, &block) in points_world.iter_mut().zip(&point_blocks) {
            *p = Vector3::from_column_slice(&problem.values(block)?);
        }
    }
    Ok(GlobalPositioningOutput { scales, summary })
}
