//! The raw `cxx` bridge to cpp/ceres_bridge.{h,cc}. Only [`super::solver`] talks to it; the enums
//! travel as small integers whose meaning is fixed by the match arms on both sides.
#[cxx::bridge(namespace = "glomesh")]
pub(crate) mod ffi {
    /// Mirrors `ceres::Solver::Options` fields that glomesh sets.
    struct SolveOptionsFfi {
        /// 0 SPARSE_SCHUR, 1 DENSE_SCHUR, 2 ITERATIVE_SCHUR, 3 SPARSE_NORMAL_CHOLESKY, 4 DENSE_QR.
        linear_solver: u8,
        max_iterations: i32,
        function_tolerance: f64,
        gradient_tolerance: f64,
        parameter_tolerance: f64,
        num_threads: i32,
        use_inner_iterations: bool,
        use_nonmonotonic_steps: bool,
        /// Ceres `line_search_interpolation_type`: BISECTION when true, CUBIC otherwise.
        bisection_line_search: bool,
    }

    /// The fields of `ceres::Solver::Summary` that glomesh reads.
    struct SolveSummaryFfi {
        initial_cost: f64,
        final_cost: f64,
        iterations: i32,
        /// 0 CONVERGENCE, 1 NO_CONVERGENCE, 2 FAILURE, 3 USER_SUCCESS, 4 USER_FAILURE.
        termination: u8,
        message: String,
        time_s: f64,
        usable: bool,
        num_residuals: i32,
        num_parameters: i32,
    }

    unsafe extern "C++" {
        include!("ceres_bridge.h");

        type CeresProblem;

        fn ceres_version() -> String;
        fn analytic_jacobian_discrepancy(
            model_id: i32,
            values: &[f64],
            observed_x: f64,
            observed_y: f64,
            observed_z: f64,
        ) -> Result<f64>;
        fn new_problem() -> UniquePtr<CeresProblem>;

        fn add_block(self: Pin<&mut CeresProblem>, values: &[f64]) -> Result<usize>;
        fn set_block_constant(
            self: Pin<&mut CeresProblem>,
            block: usize,
            constant: bool,
        ) -> Result<()>;
        fn set_quaternion_manifold(self: Pin<&mut CeresProblem>, block: usize) -> Result<()>;
        fn set_subset_manifold(
            self: Pin<&mut CeresProblem>,
            block: usize,
            constant_coords: &[usize],
        ) -> Result<()>;
        fn set_lower_bound(
            self: Pin<&mut CeresProblem>,
            block: usize,
            coord: usize,
            value: f64,
        ) -> Result<()>;
        fn set_upper_bound(
            self: Pin<&mut CeresProblem>,
            block: usize,
            coord: usize,
            value: f64,
        ) -> Result<()>;
        #[allow(clippy::too_many_arguments)]
        fn add_reprojection_residual(
            self: Pin<&mut CeresProblem>,
            cam_from_world_rotation: usize,
            cam_from_world_translation: usize,
            point_world: usize,
            intrinsics: usize,
            model_id: i32,
            observed_x: f64,
            observed_y: f64,
            loss_kind: u8,
            loss_scale: f64,
        ) -> Result<usize>;
        #[allow(clippy::too_many_arguments)]
        fn add_bearing_residual(
            self: Pin<&mut CeresProblem>,
            centre: usize,
            point: usize,
            scale: usize,
            bearing_x: f64,
            bearing_y: f64,
            bearing_z: f64,
            loss_kind: u8,
            loss_scale: f64,
        ) -> Result<usize>;
        #[allow(clippy::too_many_arguments)]
        fn add_projected_bearing_residual(
            self: Pin<&mut CeresProblem>,
            centre: usize,
            point: usize,
            bearing_x: f64,
            bearing_y: f64,
            bearing_z: f64,
            min_scale: f64,
            loss_kind: u8,
            loss_scale: f64,
        ) -> Result<usize>;
        fn projected_bearing_scale(
            centre: &[f64],
            point: &[f64],
            bearing_x: f64,
            bearing_y: f64,
            bearing_z: f64,
            min_scale: f64,
        ) -> Result<f64>;
        fn solve(
            self: Pin<&mut CeresProblem>,
            options: &SolveOptionsFfi,
        ) -> Result<SolveSummaryFfi>;
        fn block_values(self: &CeresProblem, block: usize) -> Result<Vec<f64>>;
        fn set_block_values(
            self: Pin<&mut CeresProblem>,
            block: usize,
            values: &[f64],
        ) -> Result<()>;
        fn evaluate_residuals(self: Pin<&mut CeresProblem>, apply_loss: bool) -> Result<Vec<f64>>;
    }
}
