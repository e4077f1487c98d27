//! Global positioning (GLOMAP, SPEC §2.4): with rotations known, find camera centres c_i and points
//! X_j from world bearings v_ij by minimising ρ(‖v_ij − s_ij·(X_j − c_i)‖²) with one scale
//! s_ij ≥ 1e-5 per observation.

use nalgebra::Vector3;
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
        let scale = problem.add_block(&[1.0])?;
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
