//! A safe, generic Ceres problem: parameter blocks owned on the C++ side, residual blocks of the
//! kinds glomesh needs (pixel reprojection for bundle adjustment, bearing for global positioning),
//! Levenberg–Marquardt solving and read-back. Indices are checked here before they cross the bridge
//! so that no Ceres `CHECK` can abort the process; so are values: every parameter block must be
//! finite and every quaternion block nonzero (a NaN or zero quaternion under Ceres'
//! `QuaternionManifold` trips `CHECK(UpdatePlusJacobian())` in `parameter_block.h` and aborts).
//! Anything the C++ side still throws comes back as [`SolverError::Cpp`].
//!
//! With the environment variable `GLOMESH_CERES_DEBUG` set, every solve prints Ceres'
//! per-iteration progress (stdout) and its full report (stderr): where the time goes (Jacobian,
//! linear solver), which Schur eliminator was picked, why the minimizer stopped.

use std::ops::Range;

use cxx::UniquePtr;
use nalgebra::{Vector2, Vector3};

use super::ceres::ffi;
use super::BridgeError;
use crate::camera::CameraModel;

/// Most trailing values an intrinsics block may carry beyond its model's parameters. Padding
/// lets every camera-side block of a bundle adjustment have the same tangent size (3), which is
/// what Ceres needs to pick its fixed-size Schur eliminator instead of the dynamic one.
pub const MAX_INTRINSICS_PADDING: usize = 2;

/// A quaternion block must have at least this norm: below it the manifold's normalization
/// divides by (nearly) zero.
pub const MIN_QUATERNION_NORM: f64 = 1e-12;

/// Refuses values that Ceres would turn into an abort or a meaningless solve: a parameter block
/// must be finite everywhere (Ceres checks this only in debug builds, and a NaN reaching a
/// manifold's Jacobian aborts the process).
fn check_finite(what: &str, values: &[f64]) -> Result<(), SolverError> {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some((k, v)) => Err(SolverError::InvalidInput(format!(
            "{what}: value {k} is {v} (not finite)"
        ))),
    }
}

/// Refuses a quaternion (w, x, y, z) that is not finite or has (nearly) zero norm.
fn check_quaternion(what: &str, q: &[f64]) -> Result<(), SolverError> {
    check_finite(what, q)?;
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > MIN_QUATERNION_NORM {
        Ok(())
    } else {
        Err(SolverError::InvalidInput(format!(
            "{what}: quaternion {q:?} has norm {norm}, not a rotation"
        )))
    }
}

/// A parameter block of a [`Problem`] (index in insertion order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BlockId(pub usize);

/// A residual block of a [`Problem`] (index in insertion order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ResidualId(pub usize);

/// Robust loss ρ applied to the squared residual norm s, with Ceres' definitions.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// ρ(s) = s.
    Trivial,
    /// Ceres `HuberLoss(δ)`: ρ(s) = s for s ≤ δ², 2δ√s − δ² otherwise (SPEC §4); δ in residual units.
    Huber(f64),
    /// Ceres `CauchyLoss(δ)`: ρ(s) = δ² log(1 + s/δ²).
    Cauchy(f64),
}

impl Loss {
    fn ffi(self) -> Result<(u8, f64), SolverError> {
        let (kind, scale) = match self {
            Loss::Trivial => return Ok((0, 1.0)),
            Loss::Huber(d) => (1, d),
            Loss::Cauchy(d) => (2, d),
        };
        if !(scale.is_finite() && scale > 0.0) {
            return Err(SolverError::InvalidInput(format!(
                "loss scale must be finite and > 0, got {scale}"
            )));
        }
        Ok((kind, scale))
    }
}

/// Ceres' linear solver for the Levenberg–Marquardt step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearSolver {
    /// Schur complement on points, sparse Cholesky (SuiteSparse) on the reduced camera system.
    SparseSchur,
    /// Schur complement, dense reduced system: best for few cameras.
    DenseSchur,
    /// Schur complement solved by conjugate gradients with the SCHUR_JACOBI preconditioner.
    IterativeSchur,
    /// Sparse Cholesky on the full normal equations.
    SparseNormalCholesky,
    /// Dense QR: tiny problems and tests.
    DenseQr,
}

/// Options for [`Problem::solve`] (always Levenberg–Marquardt, quiet).
#[derive(Clone, Debug, PartialEq)]
pub struct SolverOptions {
    /// Default SPARSE_SCHUR (GLOMAP global positioning and bundle adjustment, SPEC §2.4).
    pub linear_solver: LinearSolver,
    /// Default 100 iterations (GLOMAP `OptimizationBaseOptions`, SPEC §2.4).
    pub max_iterations: usize,
    /// Relative cost decrease below which the solve stops; default 1e-6 (Ceres' default).
    pub function_tolerance: f64,
    /// Default 1e-10 (Ceres' default).
    pub gradient_tolerance: f64,
    /// Default 1e-8 (Ceres' default).
    pub parameter_tolerance: f64,
    /// Threads for Jacobian evaluation and linear algebra. Default 1, not all cores as COLMAP and
    /// GLOMAP use: with several threads Ceres sums in a varying order, runs stop being
    /// reproducible bit for bit, and a fragile case (tests/sfm_synthetic.rs, no focal prior) was
    /// seen to flip between success and failure from run to run. Raise it for speed.
    pub num_threads: usize,
    /// Ceres `use_inner_iterations`: after each step, refine each independent group of blocks
    /// (in bundle adjustment: every point) with the others held (Ruhe–Wedin variable
    /// projection). Default false (Ceres' default).
    pub use_inner_iterations: bool,
    /// Ceres `use_nonmonotonic_steps`; default false (Ceres' default).
    pub use_nonmonotonic_steps: bool,
    /// Ceres `line_search_interpolation_type = BISECTION` instead of CUBIC. It matters only for
    /// problems with bounds, where the trust-region minimizer runs a projected Armijo line search
    /// on every step: a trial step then costs one cost evaluation instead of a cost-and-gradient
    /// (Jacobian) evaluation, and a step of full length (the usual case) is accepted exactly as
    /// before. Default false (Ceres' default).
    pub bisection_line_search: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            linear_solver: LinearSolver::SparseSchur,
            max_iterations: 100,
            function_tolerance: 1e-6,
            gradient_tolerance: 1e-10,
            parameter_tolerance: 1e-8,
            num_threads: 1,
            use_inner_iterations: false,
            use_nonmonotonic_steps: false,
            bisection_line_search: false,
        }
    }
}

/// Why the solver stopped (Ceres `TerminationType`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    Convergence,
    NoConvergence,
    Failure,
    UserSuccess,
    UserFailure,
}

/// What [`Problem::solve`] reports.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverSummary {
    /// ½ Σ ρ(‖r‖²) before and after, as Ceres defines cost.
    pub initial_cost: f64,
    pub final_cost: f64,
    /// Minimizer iterations, including the initial evaluation (Ceres `summary.iterations.size()`).
    pub iterations: usize,
    pub termination: Termination,
    /// Ceres' one-line explanation of the termination.
    pub message: String,
    /// Wall time of the whole solve in seconds.
    pub time_s: f64,
    /// Ceres `IsSolutionUsable()`: the blocks hold a valid state (converged or ran out of iterations).
    pub usable: bool,
    pub num_residuals: usize,
    pub num_parameters: usize,
}

/// Errors of the solver layer: bad indices or sizes caught on the Rust side, or a C++ exception.
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    #[error("parameter block {index} does not exist (problem has {count} blocks)")]
    UnknownBlock { index: usize, count: usize },
    #[error("{role} block {index} has {got} values, expected {expected}")]
    BlockSize {
        role: &'static str,
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error("invalid input: {0}")]
    InvalidInput(String),
    #[error(transparent)]
    Cpp(#[from] BridgeError),
}

fn cpp(context: &'static str) -> impl FnOnce(cxx::Exception) -> SolverError {
    move |e| {
        SolverError::Cpp(BridgeError {
            context,
            message: e.what().to_string(),
        })
    }
}

/// A Ceres problem whose parameter blocks live on the C++ side (copied in by [`Problem::add_block`],
/// read back by [`Problem::values`]).
pub struct Problem {
    inner: UniquePtr<ffi::CeresProblem>,
    block_sizes: Vec<usize>,
    /// Whether each block carries a quaternion manifold (its values must keep a nonzero norm).
    quaternion_blocks: Vec<bool>,
    /// Offset into the flat residual vector and length, per residual block.
    residual_ranges: Vec<Range<usize>>,
}

// SAFETY: the C++ problem has no thread affinity (no thread-local state, nothing shared with other
// problems), and `Problem` owns it exclusively, so moving it to another thread is sound. It is not
// `Sync`: every call goes through `&mut self` or reads through `&self` that Ceres does not mutate.
unsafe impl Send for Problem {}

impl Default for Problem {
    fn default() -> Self {
        Self::new()
    }
}

impl Problem {
    pub fn new() -> Self {
        Problem {
            inner: ffi::new_problem(),
            block_sizes: Vec::new(),
            quaternion_blocks: Vec::new(),
            residual_ranges: Vec::new(),
        }
    }

    fn inner(&mut self) -> std::pin::Pin<&mut ffi::CeresProblem> {
        self.inner.pin_mut()
    }

    fn check(&self, block: BlockId) -> Result<usize, SolverError> {
        self.block_sizes
            .get(block.0)
            .copied()
            .ok_or(SolverError::UnknownBlock {
                index: block.0,
                count: self.block_sizes.len(),
            })
    }

    fn check_size(
        &self,
        block: BlockId,
        expected: usize,
        role: &'static str,
    ) -> Result<(), SolverError> {
        let got = self.check(block)?;
        if got != expected {
            return Err(SolverError::BlockSize {
                role,
                index: block.0,
                got,
                expected,
            });
        }
        Ok(())
    }

    fn check_distinct(blocks: &[BlockId]) -> Result<(), SolverError> {
        for (i, a) in blocks.iter().enumerate() {
            if blocks[i + 1..].contains(a) {
                return Err(SolverError::InvalidInput(format!(
                    "a residual references parameter block {} twice",
                    a.0
                )));
            }
        }
        Ok(())
    }

    /// Copies `values` into a new parameter block (variable, no manifold, unbounded). Every value
    /// must be finite.
    pub fn add_block(&mut self, values: &[f64]) -> Result<BlockId, SolverError> {
        if values.is_empty() {
            return Err(SolverError::InvalidInput(
                "a parameter block needs at least one value".into(),
            ));
        }
        check_finite(
            &format!("parameter block {}", self.block_sizes.len()),
            values,
        )?;
        let index = self
            .inner()
            .add_block(values)
            .map_err(cpp("adding a parameter block"))?;
        self.block_sizes.push(values.len());
        self.quaternion_blocks.push(false);
        Ok(BlockId(index))
    }

    pub fn num_blocks(&self) -> usize {
        self.block_sizes.len()
    }

    pub fn num_residual_blocks(&self) -> usize {
        self.residual_ranges.len()
    }

    /// Number of values in `block`.
    pub fn block_size(&self, block: BlockId) -> Result<usize, SolverError> {
        self.check(block)
    }

    /// Holds the whole block fixed (or frees it again).
    pub fn set_constant(&mut self, block: BlockId, constant: bool) -> Result<(), SolverError> {
        self.check(block)?;
        self.inner()
            .set_block_constant(block.0, constant)
            .map_err(cpp("setting a block constant"))
    }

    /// Ceres `QuaternionManifold` on a 4-value block holding w, x, y, z (COLMAP order); the block
    /// must hold a nonzero quaternion (Ceres aborts on a NaN Jacobian here).
    pub fn set_quaternion_manifold(&mut self, block: BlockId) -> Result<(), SolverError> {
        self.check_size(block, 4, "quaternion")?;
        let values = self.values(block)?;
        check_quaternion(&format!("parameter block {}", block.0), &values)?;
        self.quaternion_blocks[block.0] = true;
        self.inner()
            .set_quaternion_manifold(block.0)
            .map_err(cpp("setting a quaternion manifold"))
    }

    /// Holds the listed coordinates of `block` fixed (Ceres `SubsetManifold`), replacing any
    /// manifold. An empty list clears the manifold; listing every coordinate makes the block
    /// constant instead (a SubsetManifold of tangent size 0 is not what Ceres expects).
    pub fn set_constant_coordinates(
        &mut self,
        block: BlockId,
        coords: &[usize],
    ) -> Result<(), SolverError> {
        let size = self.check(block)?;
        if let Some(&bad) = coords.iter().find(|&&c| c >= size) {
            return Err(SolverError::InvalidInput(format!(
                "constant coordinate {bad} out of range for block {} of size {size}",
                block.0
            )));
        }
        let mut unique = coords.to_vec();
        unique.sort_unstable();
        unique.dedup();
        if unique.len() == size {
            return self.set_constant(block, true);
        }
        self.inner()
            .set_subset_manifold(block.0, &unique)
            .map_err(cpp("setting a subset manifold"))
    }

    /// Lower bound on one coordinate (e.g. the global-positioning scales, s ≥ 1e-5).
    pub fn set_lower_bound(
        &mut self,
        block: BlockId,
        coord: usize,
        value: f64,
    ) -> Result<(), SolverError> {
        self.check_coord(block, coord)?;
        Self::check_bound(value)?;
        self.inner()
            .set_lower_bound(block.0, coord, value)
            .map_err(cpp("setting a lower bound"))
    }

    /// Upper bound on one coordinate.
    pub fn set_upper_bound(
        &mut self,
        block: BlockId,
        coord: usize,
        value: f64,
    ) -> Result<(), SolverError> {
        self.check_coord(block, coord)?;
        Self::check_bound(value)?;
        self.inner()
            .set_upper_bound(block.0, coord, value)
            .map_err(cpp("setting an upper bound"))
    }

    /// A bound may be infinite (no bound) but not NaN, which makes every comparison false.
    fn check_bound(value: f64) -> Result<(), SolverError> {
        if value.is_nan() {
            return Err(SolverError::InvalidInput("a bound is NaN".into()));
        }
        Ok(())
    }

    fn check_coord(&self, block: BlockId, coord: usize) -> Result<(), SolverError> {
        let size = self.check(block)?;
        if coord >= size {
            return Err(SolverError::InvalidInput(format!(
                "coordinate {coord} out of range for block {} of size {size}",
                block.0
            )));
        }
        Ok(())
    }

    fn push_residual(&mut self, index: usize, len: usize) -> ResidualId {
        let start = self.residual_ranges.last().map_or(0, |r| r.end);
        self.residual_ranges.push(start..start + len);
        debug_assert_eq!(index + 1, self.residual_ranges.len());
        ResidualId(index)
    }

    /// Pixel reprojection residual `project(model, intrinsics, R·X + t) − observed` (2 values),
    /// with R from the w,x,y,z quaternion in `rotation`, t = `translation` (cam_from_world), X =
    /// `point_world`, and the projection of [`crate::camera::Camera::project`]. The intrinsics
    /// block holds `model.num_params()` values, optionally followed by up to
    /// [`MAX_INTRINSICS_PADDING`] padding values that the residual ignores (zero Jacobian).
    #[allow(clippy::too_many_arguments)]
    pub fn add_reprojection(
        &mut self,
        rotation: BlockId,
        translation: BlockId,
        point_world: BlockId,
        intrinsics: BlockId,
        model: CameraModel,
        observed: Vector2<f64>,
        loss: Loss,
    ) -> Result<ResidualId, SolverError> {
        self.check_size(rotation, 4, "rotation")?;
        self.check_size(translation, 3, "translation")?;
        self.check_size(point_world, 3, "point")?;
        let intrinsics_size = self.check(intrinsics)?;
        if !(model.num_params()..=model.num_params() + MAX_INTRINSICS_PADDING)
            .contains(&intrinsics_size)
        {
            return Err(SolverError::BlockSize {
                role: "intrinsics",
                index: intrinsics.0,
                got: intrinsics_size,
                expected: model.num_params(),
            });
        }
        Self::check_distinct(&[rotation, translation, point_world, intrinsics])?;
        check_finite("observed pixel", observed.as_slice())?;
        let (kind, scale) = loss.ffi()?;
        let index = self
            .inner()
            .add_reprojection_residual(
                rotation.0,
                translation.0,
                point_world.0,
                intrinsics.0,
                model.id(),
                observed.x,
                observed.y,
                kind,
                scale,
            )
            .map_err(cpp("adding a reprojection residual"))?;
        Ok(self.push_residual(index, 2))
    }

    /// Global-positioning residual `v − s·(X − c)` (3 values), SPEC §2.4: `centre` c (3), `point`
    /// X (3), `scale` s (1), `bearing_world` v fixed.
    pub fn add_bearing(
        &mut self,
        centre: BlockId,
        point: BlockId,
        scale: BlockId,
        bearing_world: Vector3<f64>,
        loss: Loss,
    ) -> Result<ResidualId, SolverError> {
        self.check_size(centre, 3, "centre")?;
        self.check_size(point, 3, "point")?;
        self.check_size(scale, 1, "scale")?;
        Self::check_distinct(&[centre, point, scale])?;
        check_finite("bearing", bearing_world.as_slice())?;
        let (kind, loss_scale) = loss.ffi()?;
        let index = self
            .inner()
            .add_bearing_residual(
                centre.0,
                point.0,
                scale.0,
                bearing_world.x,
                bearing_world.y,
                bearing_world.z,
                kind,
                loss_scale,
            )
            .map_err(cpp("adding a bearing residual"))?;
        Ok(self.push_residual(index, 3))
    }

    /// [`Problem::add_bearing`]'s residual with its scale minimized out (3 values):
    /// `v − s*·(X − c)` with `s* = max(min_scale, vᵀ(X − c)/‖X − c‖²)`, the best scale ≥
    /// `min_scale` for the current c and X (see [`projected_bearing_scale`]). Since ρ is
    /// increasing, ρ of this residual is the bearing term's minimum over its scale.
    pub fn add_projected_bearing(
        &mut self,
        centre: BlockId,
        point: BlockId,
        bearing_world: Vector3<f64>,
        min_scale: f64,
        loss: Loss,
    ) -> Result<ResidualId, SolverError> {
        self.check_size(centre, 3, "centre")?;
        self.check_size(point, 3, "point")?;
        Self::check_distinct(&[centre, point])?;
        check_finite("bearing", bearing_world.as_slice())?;
        if !(min_scale.is_finite() && min_scale >= 0.0) {
            return Err(SolverError::InvalidInput(format!(
                "min_scale must be finite and ≥ 0, got {min_scale}"
            )));
        }
        let (kind, loss_scale) = loss.ffi()?;
        let index = self
            .inner()
            .add_projected_bearing_residual(
                centre.0,
                point.0,
                bearing_world.x,
                bearing_world.y,
                bearing_world.z,
                min_scale,
                kind,
                loss_scale,
            )
            .map_err(cpp("adding a projected bearing residual"))?;
        Ok(self.push_residual(index, 3))
    }

    /// Runs Levenberg–Marquardt; the blocks hold the result afterwards.
    pub fn solve(&mut self, options: &SolverOptions) -> Result<SolverSummary, SolverError> {
        let max_iterations = i32::try_from(options.max_iterations)
            .map_err(|_| SolverError::InvalidInput("max_iterations too large".into()))?;
        let num_threads = i32::try_from(options.num_threads.max(1))
            .map_err(|_| SolverError::InvalidInput("num_threads too large".into()))?;
        let ffi_options = ffi::SolveOptionsFfi {
            linear_solver: match options.linear_solver {
                LinearSolver::SparseSchur => 0,
                LinearSolver::DenseSchur => 1,
                LinearSolver::IterativeSchur => 2,
                LinearSolver::SparseNormalCholesky => 3,
                LinearSolver::DenseQr => 4,
            },
            max_iterations,
            function_tolerance: options.function_tolerance,
            gradient_tolerance: options.gradient_tolerance,
            parameter_tolerance: options.parameter_tolerance,
            num_threads,
            use_inner_iterations: options.use_inner_iterations,
            use_nonmonotonic_steps: options.use_nonmonotonic_steps,
            bisection_line_search: options.bisection_line_search,
        };
        let s = self.inner().solve(&ffi_options).map_err(cpp("solving"))?;
        Ok(SolverSummary {
            initial_cost: s.initial_cost,
            final_cost: s.final_cost,
            iterations: usize::try_from(s.iterations).unwrap_or(0),
            termination: match s.termination {
                0 => Termination::Convergence,
                1 => Termination::NoConvergence,
                3 => Termination::UserSuccess,
                4 => Termination::UserFailure,
                _ => Termination::Failure,
            },
            message: s.message,
            time_s: s.time_s,
            usable: s.usable,
            num_residuals: usize::try_from(s.num_residuals).unwrap_or(0),
            num_parameters: usize::try_from(s.num_parameters).unwrap_or(0),
        })
    }

    /// The current values of `block`.
    pub fn values(&self, block: BlockId) -> Result<Vec<f64>, SolverError> {
        self.check(block)?;
        self.inner
            .block_values(block.0)
            .map_err(cpp("reading a block"))
    }

    /// Overwrites the values of `block` (same size; finite, and a nonzero quaternion where the
    /// block has a quaternion manifold).
    pub fn set_values(&mut self, block: BlockId, values: &[f64]) -> Result<(), SolverError> {
        self.check_size(block, values.len(), "new values for")?;
        let what = format!("new values for parameter block {}", block.0);
        if self.quaternion_blocks[block.0] {
            check_quaternion(&what, values)?;
        } else {
            check_finite(&what, values)?;
        }
        self.inner()
            .set_block_values(block.0, values)
            .map_err(cpp("writing a block"))
    }

    /// All residuals at the current state, residual blocks in insertion order (see
    /// [`Problem::residual_range`]). Without `apply_loss` these are the raw residuals (pixels for
    /// reprojection, `v − s·(X − c)` for bearings); with it, each block is rescaled by its loss as
    /// Ceres does for its Gauss–Newton step (`Problem::EvaluateOptions::apply_loss_function`).
    pub fn residuals(&mut self, apply_loss: bool) -> Result<Vec<f64>, SolverError> {
        self.inner()
            .evaluate_residuals(apply_loss)
            .map_err(cpp("evaluating residuals"))
    }

    /// Where residual block `id` sits in [`Problem::residuals`].
    pub fn residual_range(&self, id: ResidualId) -> Option<Range<usize>> {
        self.residual_ranges.get(id.0).cloned()
    }
}

/// The Ceres version the crate links (e.g. "2.1.0").
pub fn ceres_version() -> String {
    ffi::ceres_version()
}

/// The scale [`Problem::add_projected_bearing`] uses: `max(min_scale, vᵀd/‖d‖²)`, d = X − c
/// (`min_scale` when d = 0).
pub fn projected_bearing_scale(
    centre: &Vector3<f64>,
    point: &Vector3<f64>,
    bearing_world: &Vector3<f64>,
    min_scale: f64,
) -> Result<f64, SolverError> {
    ffi::projected_bearing_scale(
        centre.as_slice(),
        point.as_slice(),
        bearing_world.x,
        bearing_world.y,
        bearing_world.z,
        min_scale,
    )
    .map_err(cpp("computing a projected bearing scale"))
}

/// Which cost [`analytic_jacobian_discrepancy`] checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CostKind {
    /// [`Problem::add_reprojection`]'s residual; values = quaternion w,x,y,z (4), translation (3),
    /// point (3), intrinsics (`model.num_params()`); `observed` = (pixel x, pixel y, unused).
    Reprojection(CameraModel),
    /// [`Problem::add_bearing`]'s residual; values = centre (3), point (3), scale (1);
    /// `observed` = the bearing.
    Bearing,
    /// [`Problem::add_projected_bearing`]'s residual with min_scale 1e-5; values = centre (3),
    /// point (3); `observed` = the bearing.
    ProjectedBearing,
}

/// The largest difference |analytic − autodiff| / max(1, |autodiff|) between the hand-written
/// Jacobians (and residual) the solver uses and Ceres' automatic differentiation of the same
/// residual, at `values`. A check for the
/// tests: the analytic Jacobians are what makes an iteration cheap, autodiff is the reference.
pub fn analytic_jacobian_discrepancy(
    kind: CostKind,
    values: &[f64],
    observed: Vector3<f64>,
) -> Result<f64, SolverError> {
    let model_id = match kind {
        CostKind::Reprojection(model) => model.id(),
        CostKind::Bearing => -1,
        CostKind::ProjectedBearing => -2,
    };
    ffi::analytic_jacobian_discrepancy(model_id, values, observed.x, observed.y, observed.z)
        .map_err(cpp("comparing Jacobians"))
}

#[cfg(test)]
mod tests;
