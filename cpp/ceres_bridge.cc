#include "ceres_bridge.h"
#include "ceres_costs.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <stdexcept>
#include <string>

#include "glomesh/src/bridge/ceres.rs.h"

namespace glomesh {
namespace {

ceres::LossFunction* make_loss(uint8_t kind, double scale) {
  if (kind != 0 && !(std::isfinite(scale) && scale > 0.0)) {
    throw std::invalid_argument("loss scale must be finite and > 0, got " + std::to_string(scale));
  }
  switch (kind) {
    case 0: return nullptr;
    case 1: return new ceres::HuberLoss(scale);
    case 2: return new ceres::CauchyLoss(scale);
    default: throw std::invalid_argument("unknown loss kind " + std::to_string(kind));
  }
}

// Ceres logs through glog; uninitialized glog would print every INFO/WARNING to stderr. Raise the
// threshold to ERROR once, unless the host program set up glog itself.
void quiet_glog_once() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (!google::IsGoogleLoggingInitialized() && FLAGS_minloglevel < google::GLOG_ERROR) {
      FLAGS_minloglevel = google::GLOG_ERROR;
    }
  });
}

}  // namespace

// Largest |analytic − autodiff| / max(1, |autodiff|) over the residual and every Jacobian entry of one reprojection
// (model `model_id`) or, for model_id −1, one bearing term; the parameter blocks are given flat
// in the cost's order. Lets the Rust tests hold the hand-written Jacobians to Ceres' autodiff.
double analytic_jacobian_discrepancy(int32_t model_id, rust::Slice<const double> values,
                                     double observed_x, double observed_y, double observed_z) {
  std::unique_ptr<ceres::CostFunction> analytic, autodiff;
  if (model_id == -2) {
    analytic.reset(new ProjectedBearingCost(observed_x, observed_y, observed_z, 1e-5));
    autodiff.reset(new ceres::AutoDiffCostFunction<ProjectedBearingReference, 3, 3, 3>(
        new ProjectedBearingReference{{observed_x, observed_y, observed_z}, 1e-5}));
  } else if (model_id == -1) {
    analytic.reset(new AnalyticBearingCost(observed_x, observed_y, observed_z));
    autodiff.reset(new ceres::AutoDiffCostFunction<BearingCost, 3, 3, 3, 1>(
        new BearingCost{{observed_x, observed_y, observed_z}}));
  } else {
    analytic.reset(make_reprojection_for(model_id, observed_x, observed_y, true));
    autodiff.reset(make_reprojection_for(model_id, observed_x, observed_y, false));
  }
  const std::vector<int32_t>& sizes = analytic->parameter_block_sizes();
  size_t total = 0;
  for (int32_t size : sizes) total += static_cast<size_t>(size);
  if (values.size() != total) {
    throw std::invalid_argument("expected " + std::to_string(total) + " parameter values, got " +
                                std::to_string(values.size()));
  }
  std::vector<const double*> blocks;
  size_t offset = 0;
  for (int32_t size : sizes) {
    blocks.push_back(values.data() + offset);
    offset += static_cast<size_t>(size);
  }
  const int num_residuals = analytic->num_residuals();
  std::vector<double> res_a(num_residuals), res_b(num_residuals);
  std::vector<std::vector<double>> jac_a, jac_b;
  std::vector<double*> ptr_a, ptr_b;
  for (int32_t size : sizes) {
    jac_a.emplace_back(num_residuals * size);
    jac_b.emplace_back(num_residuals * size);
  }
  for (size_t k = 0; k < sizes.size(); ++k) {
    ptr_a.push_back(jac_a[k].data());
    ptr_b.push_back(jac_b[k].data());
  }
  if (!analytic->Evaluate(blocks.data(), res_a.data(), ptr_a.data()) ||
      !autodiff->Evaluate(blocks.data(), res_b.data(), ptr_b.data())) {
    throw std::runtime_error("a cost function failed to evaluate");
  }
  double worst = 0.0;
  auto compare = [&worst](double a, double b) {
    worst = std::max(worst, std::abs(a - b) / std::max(1.0, std::abs(b)));
  };
  for (int i = 0; i < num_residuals; ++i) compare(res_a[i], res_b[i]);
  for (size_t k = 0; k < sizes.size(); ++k) {
    for (size_t i = 0; i < jac_a[k].size(); ++i) compare(jac_a[k][i], jac_b[k][i]);
  }
  return worst;
}

rust::String ceres_version() { return rust::String(CERES_VERSION_STRING); }

std::unique_ptr<CeresProblem> new_problem() {
  quiet_glog_once();
  return std::make_unique<CeresProblem>();
}

CeresProblem::CeresProblem() : problem_(std::make_unique<ceres::Problem>()) {}
CeresProblem::~CeresProblem() = default;

size_t CeresProblem::block_size(size_t block) const {
  if (block >= blocks_.size()) {
    throw std::out_of_range("parameter block " + std::to_string(block) + " out of range (" +
                            std::to_string(blocks_.size()) + " blocks)");
  }
  return blocks_[block]->size();
}

double* CeresProblem::block_ptr(size_t block) const {
  block_size(block);
  return blocks_[block]->data();
}

void CeresProblem::expect_size(size_t block, size_t size, const char* role) const {
  const size_t got = block_size(block);
  if (got != size) {
    throw std::invalid_argument(std::string(role) + " block " + std::to_string(block) + " has " +
                                std::to_string(got) + " values, expected " + std::to_string(size));
  }
}

size_t CeresProblem::add_block(rust::Slice<const double> values) {
  if (values.empty()) throw std::invalid_argument("a parameter block needs at least one value");
  blocks_.push_back(std::make_unique<std::vector<double>>(values.begin(), values.end()));
  problem_->AddParameterBlock(blocks_.back()->data(), static_cast<int>(values.size()));
  return blocks_.size() - 1;
}


void CeresProblem::set_block_constant(size_t block, bool constant) {
  double* ptr = block_ptr(block);
  if (constant) {
    problem_->SetParameterBlockConstant(ptr);
  } else {
    problem_->SetParameterBlockVariable(ptr);
  }
}

void CeresProblem::set_quaternion_manifold(size_t block) {
  expect_size(block, 4, "quaternion");
  problem_->SetManifold(block_ptr(block), new ceres::QuaternionManifold());
}

void CeresProblem::set_subset_manifold(size_t block, rust::Slice<const size_t> constant_coords) {
  const size_t size = block_size(block);
  std::vector<int> coords;
  for (size_t c : constant_coords) {
    if (c >= size) {
      throw std::out_of_range("constant coordinate " + std::to_string(c) + " out of range for block " +
                              std::to_string(block) + " of size " + std::to_string(size));
    }
    coords.push_back(static_cast<int>(c));
  }
  std::sort(coords.begin(), coords.end());
  coords.erase(std::unique(coords.begin(), coords.end()), coords.end());
  if (coords.empty()) {
    problem_->SetManifold(block_ptr(block), nullptr);
  } else if (coords.size() == size) {
    throw std::invalid_argument("subset manifold would hold all " + std::to_string(size) +
                                " coordinates of block " + std::to_string(block) +
                                " constant: set the block constant instead");
  } else {
    problem_->SetManifold(block_ptr(block), new ceres::SubsetManifold(static_cast<int>(size), coords));
  }
}

void CeresProblem::set_lower_bound(size_t block, size_t coord, double value) {
  const size_t size = block_size(block);
  if (coord >= size) throw std::out_of_range("bound coordinate " + std::to_string(coord) + " out of range");
  problem_->SetParameterLowerBound(block_ptr(block), static_cast<int>(coord), value);
}

void CeresProblem::set_upper_bound(size_t block, size_t coord, double value) {
  const size_t size = block_size(block);
  if (coord >= size) throw std::out_of_range("bound coordinate " + std::to_string(coord) + " out of range");
  problem_->SetParameterUpperBound(block_ptr(block), static_cast<int>(coord), value);
}

static void expect_distinct(std::initializer_list<size_t> blocks) {
  std::vector<size_t> sorted(blocks);
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) {
    throw std::invalid_argument("a residual references the same parameter block twice");
  }
}

size_t CeresProblem::add_reprojection_residual(size_t rotation, size_t translation, size_t point,
                                               size_t intrinsics, int32_t model_id, double observed_x,
                                               double observed_y, uint8_t loss_kind, double loss_scale) {
  const int num_params = model_num_params(model_id);
  if (num_params < 0) throw std::invalid_argument("unknown camera model id " + std::to_string(model_id));
  expect_size(rotation, 4, "rotation");
  expect_size(translation, 3, "translation");
  expect_size(point, 3, "point");
  const size_t intrinsics_size = block_size(intrinsics);
  if (intrinsics_size < static_cast<size_t>(num_params) ||
      intrinsics_size > static_cast<size_t>(num_params) + 2) {
    throw std::invalid_argument("intrinsics block " + std::to_string(intrinsics) + " has " +
                                std::to_string(intrinsics_size) + " values, expected " +
                                std::to_string(num_params) + " (+ at most 2 padding)");
  }
  expect_distinct({rotation, translation, point, intrinsics});
  ceres::CostFunction* cost = make_padded_reprojection(
      model_id, observed_x, observed_y, static_cast<int>(intrinsics_size) - num_params);
  ceres::LossFunction* loss = nullptr;
  try {
    loss = make_loss(loss_kind, loss_scale);
  } catch (...) {
    delete cost;
    throw;
  }
  problem_->AddResidualBlock(cost, loss, block_ptr(rotation), block_ptr(translation), block_ptr(point),
                             block_ptr(intrinsics));
  return num_residual_blocks_++;
}

size_t CeresProblem::add_bearing_residual(size_t centre, size_t point, size_t scale, double bearing_x,
                                          double bearing_y, double bearing_z, uint8_t loss_kind,
                                          double loss_scale) {
  expect_size(centre, 3, "centre");
  expect_size(point, 3, "point");
  expect_size(scale, 1, "scale");
  expect_distinct({centre, point, scale});
  ceres::LossFunction* loss = make_loss(loss_kind, loss_scale);
  auto* cost = new AnalyticBearingCost(bearing_x, bearing_y, bearing_z);
  problem_->AddResidualBlock(cost, loss, block_ptr(centre), block_ptr(point), block_ptr(scale));
  return num_residual_blocks_++;
}

size_t CeresProblem::add_projected_bearing_residual(size_t centre, size_t point, double bearing_x,
                                                    double bearing_y, double bearing_z,
                                                    double min_scale, uint8_t loss_kind,
                                                    double loss_scale) {
  expect_size(centre, 3, "centre");
  expect_size(point, 3, "point");
  expect_distinct({centre, point});
  if (!(std::isfinite(min_scale) && min_scale >= 0.0)) {
    throw std::invalid_argument("min_scale must be finite and >= 0");
  }
  ceres::LossFunction* loss = make_loss(loss_kind, loss_scale);
  auto* cost = new ProjectedBearingCost(bearing_x, bearing_y, bearing_z, min_scale);
  problem_->AddResidualBlock(cost, loss, block_ptr(centre), block_ptr(point));
  return num_residual_blocks_++;
}

double projected_bearing_scale(rust::Slice<const double> centre, rust::Slice<const double> point,
                               double bearing_x, double bearing_y, double bearing_z,
                               double min_scale) {
  if (centre.size() != 3 || point.size() != 3) throw std::invalid_argument("need 3-vectors");
  const double v[3] = {bearing_x, bearing_y, bearing_z};
  const double d[3] = {point[0] - centre[0], point[1] - centre[1], point[2] - centre[2]};
  return ProjectedBearingCost::optimal_scale(v, d, min_scale);
}

SolveSummaryFfi CeresProblem::solve(const SolveOptionsFfi& in) {
  ceres::Solver::Options options;
  options.minimizer_type = ceres::TRUST_REGION;
  options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  switch (in.linear_solver) {
    case 0: options.linear_solver_type = ceres::SPARSE_SCHUR; break;
    case 1: options.linear_solver_type = ceres::DENSE_SCHUR; break;
    case 2:
      options.linear_solver_type = ceres::ITERATIVE_SCHUR;
      options.preconditioner_type = ceres::SCHUR_JACOBI;
      break;
    case 3: options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY; break;
    case 4: options.linear_solver_type = ceres::DENSE_QR; break;
    default: throw std::invalid_argument("unknown linear solver " + std::to_string(in.linear_solver));
  }
  options.max_num_iterations = in.max_iterations;
  options.function_tolerance = in.function_tolerance;
  options.gradient_tolerance = in.gradient_tolerance;
  options.parameter_tolerance = in.parameter_tolerance;
  options.num_threads = in.num_threads;
  options.use_inner_iterations = in.use_inner_iterations;
  options.use_nonmonotonic_steps = in.use_nonmonotonic_steps;
  options.line_search_interpolation_type =
      in.bisection_line_search ? ceres::BISECTION : ceres::CUBIC;
  options.minimizer_progress_to_stdout = false;
  options.logging_type = ceres::SILENT;
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("invalid solver options: " + error);

  ceres::Solver::Summary summary;
  static const bool verbose = std::getenv("GLOMESH_CERES_DEBUG") != nullptr;
  if (verbose) {
    options.minimizer_progress_to_stdout = true;
    options.logging_type = ceres::PER_MINIMIZER_ITERATION;
  }
  ceres::Solve(options, problem_.get(), &summary);
  if (verbose) std::fprintf(stderr, "%s\n", summary.FullReport().c_str());

  SolveSummaryFfi out;
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  out.iterations = static_cast<int32_t>(summary.iterations.size());
  switch (summary.termination_type) {
    case ceres::CONVERGENCE: out.termination = 0; break;
    case ceres::NO_CONVERGENCE: out.termination = 1; break;
    case ceres::FAILURE: out.termination = 2; break;
    case ceres::USER_SUCCESS: out.termination = 3; break;
    case ceres::USER_FAILURE: out.termination = 4; break;
  }
  out.message = rust::String(summary.message);
  out.time_s = summary.total_time_in_seconds;
  out.usable = summary.IsSolutionUsable();
  out.num_residuals = summary.num_residuals;
  out.num_parameters = summary.num_parameters;
  return out;
}

rust::Vec<double> CeresProblem::block_values(size_t block) const {
  block_size(block);
  rust::Vec<double> out;
  for (double v : *blocks_[block]) out.push_back(v);
  return out;
}

void CeresProblem::set_block_values(size_t block, rust::Slice<const double> values) {
  const size_t size = block_size(block);
  if (values.size() != size) {
    throw std::invalid_argument("new values for block " + std::to_string(block) + ": got " +
                                std::to_string(values.size()) + ", block has " + std::to_string(size));
  }
  std::copy(values.begin(), values.end(), blocks_[block]->begin());
}

rust::Vec<double> CeresProblem::evaluate_residuals(bool apply_loss) {
  ceres::Problem::EvaluateOptions options;
  options.apply_loss_function = apply_loss;
  double cost = 0.0;
  std::vector<double> residuals;
  if (!problem_->Evaluate(options, &cost, &residuals, nullptr, nullptr)) {
    throw std::runtime_error("Ceres could not evaluate the residuals");
  }
  rust::Vec<double> out;
  out.reserve(residuals.size());
  for (double r : residuals) out.push_back(r);
  return out;
}

}  // namespace glomesh
