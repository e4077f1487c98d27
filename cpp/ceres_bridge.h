// A generic Ceres problem that Rust fills: it owns copies of the parameter blocks, so no pointer
// into Rust memory is ever held, and every precondition Ceres would CHECK (abort on) is tested here
// first and thrown as an exception, which `cxx` hands to Rust as an `Err`.
#pragma once
#include <memory>
#include <vector>

#include "rust/cxx.h"

namespace ceres {
class Problem;
}

namespace glomesh {

struct SolveOptionsFfi;
struct SolveSummaryFfi;

class CeresProblem {
 public:
  CeresProblem();
  ~CeresProblem();

  size_t add_block(rust::Slice<const double> values);
  void set_block_constant(size_t block, bool constant);
  void set_quaternion_manifold(size_t block);
  void set_subset_manifold(size_t block, rust::Slice<const size_t> constant_coords);
  void set_lower_bound(size_t block, size_t coord, double value);
  void set_upper_bound(size_t block, size_t coord, double value);
  size_t add_reprojection_residual(size_t cam_from_world_rotation, size_t cam_from_world_translation,
                                   size_t point_world, size_t intrinsics, int32_t model_id,
                                   double observed_x, double observed_y, uint8_t loss_kind,
                                   double loss_scale);
  size_t add_bearing_residual(size_t centre, size_t point, size_t scale, double bearing_x,
                              double bearing_y, double bearing_z, uint8_t loss_kind,
                              double loss_scale);
  size_t add_projected_bearing_residual(size_t centre, size_t point, double bearing_x,
                                        double bearing_y, double bearing_z, double min_scale,
                                        uint8_t loss_kind, double loss_scale);
  SolveSummaryFfi solve(const SolveOptionsFfi& options);
  rust::Vec<double> block_values(size_t block) const;
  void set_block_values(size_t block, rust::Slice<const double> values);
  rust::Vec<double> evaluate_residuals(bool apply_loss);

 private:
  double* block_ptr(size_t block) const;
  size_t block_size(size_t block) const;
  void expect_size(size_t block, size_t size, const char* role) const;

  // unique_ptr per block: the addresses Ceres keys on must not move when the outer vector grows.
  std::vector<std::unique_ptr<std::vector<double>>> blocks_;
  std::unique_ptr<ceres::Problem> problem_;
  size_t num_residual_blocks_ = 0;
};

rust::String ceres_version();
double projected_bearing_scale(rust::Slice<const double> centre, rust::Slice<const double> point,
                               double bearing_x, double bearing_y, double bearing_z,
                               double min_scale);
double analytic_jacobian_discrepancy(int32_t model_id, rust::Slice<const double> values,
                                     double observed_x, double observed_y, double observed_z);
std::unique_ptr<CeresProblem> new_problem();

}  // namespace glomesh
