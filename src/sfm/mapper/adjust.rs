//! Bundle adjustment as the mapper runs it (rounds with filtering, the early rounds' looser
//! tolerances, the final solve), and what its solves and filters reported.

use crate::bridge::bundle_adjustment::BundleAdjustmentOptions;
use crate::bridge::solver::{LinearSolver, SolverError};
use crate::sfm::filtering::{FilterCounts, Reconstruction};

use super::SfmOptions;

pub(super) struct Adjuster<'a> {
    options: &'a SfmOptions,
    ba_options: BundleAdjustmentOptions,
    /// Intrinsics stay fixed while fewer images are registered (a two-image model cannot tell a
    /// focal from a depth).
    min_images_for_intrinsics: usize,
    /// Levenberg–Marquardt iterations of each solve, in order.
    pub iterations: Vec<usize>,
    /// What each filter pass removed, in order.
    pub filters: Vec<FilterCounts>,
}

impl<'a> Adjuster<'a> {
    pub fn new(
        options: &'a SfmOptions,
        num_images: usize,
        min_images_for_intrinsics: usize,
    ) -> Self {
        let mut ba_options = options.bundle_adjustment.clone();
        if num_images <= options.dense_schur_max_images {
            ba_options.solver.linear_solver = LinearSolver::DenseSchur;
        }
        Adjuster {
            options,
            ba_options,
            min_images_for_intrinsics,
            iterations: Vec::new(),
            filters: Vec::new(),
        }
    }

    /// One bundle adjustment: an early round (iteration cap and function tolerance of the
    /// rounds before retriangulation) or the final one.
    pub fn solve(
        &mut self,
        reconstruction: &mut Reconstruction,
        staged: bool,
        final_solve: bool,
    ) -> Result<(), SolverError> {
        let options = self.options;
        let mut stage_options = self.ba_options.clone();
        if !final_solve {
            stage_options.solver.max_iterations = options.early_round_max_iterations;
            stage_options.solver.function_tolerance = options.early_round_function_tolerance;
        }
        let registered = reconstruction.registered.iter().filter(|&&r| r).count();
        if registered < self.min_images_for_intrinsics {
            stage_options.refine_focal = false;
            stage_options.refine_extra = false;
            stage_options.refine_principal_point = false;
        }
        // Staged (GLOMAP): positions first with the rotations held, then everything.
        let stages: &[bool] = if staged { &[false, true] } else { &[true] };
        for &refine_rotations in stages {
            stage_options.refine_rotations = refine_rotations && self.ba_options.refine_rotations;
            let summary = reconstruction.bundle_adjust(
                &stage_options,
                options.min_observations_per_image,
                options.bundle_adjustment_min_track_length,
            )?;
            self.iterations.extend(summary.map(|s| s.iterations));
        }
        Ok(())
    }

    /// An early round and its filter pass.
    pub fn adjust_and_filter(
        &mut self,
        reconstruction: &mut Reconstruction,
    ) -> Result<(), SolverError> {
        self.solve(reconstruction, false, false)?;
        self.filters.push(reconstruction.filter(self.options));
        Ok(())
    }

    /// The rounds before registration and retriangulation: BA and filtering until a filter pass
    /// removes almost nothing.
    pub fn rounds(&mut self, reconstruction: &mut Reconstruction) -> Result<(), SolverError> {
        let options = self.options;
        for _ in 0..options.bundle_adjustment_rounds {
            self.solve(reconstruction, options.staged_bundle_adjustment, false)?;
            let observations_before = reconstruction.num_observations();
            let counts = reconstruction.filter(options);
            // GLOMAP stops the rounds once the reprojection filter removes almost nothing: the
            // next BA would start at (nearly) its own optimum. Points dropped for a small
            // triangulation angle do not count, as in GLOMAP, which applies that filter only
            // after the rounds; removing such weak points barely moves the others.
            let removed = counts.observations_reprojection as f64;
            self.filters.push(counts);
            if removed <= options.min_filtered_fraction_for_next_round * observations_before as f64
            {
                break;
            }
        }
        Ok(())
    }
}
