#include "ceres_bridge.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>

#include "glomesh/src/bridge/ceres.rs.h"

namespace glomesh {
namespace {

// COLMAP model ids (SPEC §1) and their parameter counts.
constexpr int kSimplePinhole = 0;
constexpr int kPinhole = 1;
constexpr int kSimpleRadial = 2;
constexpr int kRadial = 3;
constexpr int kOpenCv = 4;

int model_num_params(int model) {
  switch (model) {
    case kSimplePinhole: return 3;
    case kPinhole: return 4;
    case kSimpleRadial: return 4;
    case kRadial: return 5;
    case kOpenCv: return 8;
    default: return -1;
  }
}

// Pixel of a camera-frame point, mirroring src/camera.rs (`Camera::project`) term for term:
// normalized (u, v) = (x/z, y/z), distorted = (u, v) + distortion(u, v), pixel = f·distorted + c.
template <int Model, typename T>
void image_from_cam(const T* params, const T* point_cam, T* pixel) {
  const T u = point_cam[0] / point_cam[2];
  const T v = point_cam[1] / point_cam[2];
  T du = T(0), dv = T(0);
  T fx, fy, cx, cy;
  if constexpr (Model == kSimplePinhole || Model == kSimpleRadial || Model == kRadial) {
    fx = params[0];
    fy = params[0];
    cx = params[1];
    cy = params[2];
  } else {
    fx = params[0];
    fy = params[1];
    cx = params[2];
    cy = params[3];
  }
  const T u2 = u * u, v2 = v * v, uv = u * v;
  const T r2 = u2 + v2;
  if constexpr (Model == kSimpleRadial) {
    const T radial = params[3] * r2;
    du = u * radial;
    dv = v * radial;
  } else if constexpr (Model == kRadial) {
    const T radial = params[3] * r2 + params[4] * r2 * r2;
    du = u * radial;
    dv = v * radial;
  } else if constexpr (Model == kOpenCv) {
    const T k1 = params[4], k2 = params[5], p1 = params[6], p2 = params[7];
    const T radial = k1 * r2 + k2 * r2 * r2;
    du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
    dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
  }
  pixel[0] = fx * (u + du) + cx;
  pixel[1] = fy * (v + dv) + cy;
}

// residual = project(model, params, R·X + t) − observed, in pixels. R from a w,x,y,z quaternion;
// QuaternionRotatePoint divides by the norm, so a slightly non-unit input still means a rotation.
template <int Model>
struct ReprojectionCost {
  double observed_x;
  double observed_y;

  template <typename T>
  bool operator()(const T* rotation, const T* translation, const T* point, const T* params,
                  T* residual) const {
    T point_cam[3];
    ceres::QuaternionRotatePoint(rotation, point, point_cam);
    point_cam[0] += translation[0];
    point_cam[1] += translation[1];
    point_cam[2] += translation[2];
    T pixel[2];
    image_from_cam<Model>(params, point_cam, pixel);
    residual[0] = pixel[0] - T(observed_x);
    residual[1] = pixel[1] - T(observed_y);
    return true;
  }
};

template <int Model, int NumParams>
ceres::CostFunction* make_reprojection(double x, double y) {
  return new ceres::AutoDiffCostFunction<ReprojectionCost<Model>, 2, 4, 3, 3, NumParams>(
      new ReprojectionCost<Model>{x, y});
}

// GLOMAP's global positioning term (SPEC §2.4): r = v − s·(X − c), v the fixed world bearing.
struct BearingCost {
  double bearing[3];

  template <typename T>
  bool operator()(const T* centre, const T* point, const T* scale, T* residual) const {
    for (int k = 0; k < 3; ++k) {
      residual[k] = T(bearing[k]) - scale[0] * (point[k] - centre[k]);
    }
    return true;
  }
};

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
  expect_size(intrinsics, static_cast<size_t>(num_params), "intrinsics");
  expect_distinct({rotation, translation, point, intrinsics});
  ceres::CostFunction* cost = nullptr;
  switch (model_id) {
    case kSimplePinhole: cost = make_reprojection<kSimplePinhole, 3>(observed_x, observed_y); break;
    case kPinhole: cost = make_reprojection<kPinhole, 4>(observed_x, observed_y); break;
    case kSimpleRadial: cost = make_reprojection<kSimpleRadial, 4>(observed_x, observed_y); break;
    case kRadial: cost = make_reprojection<kRadial, 5>(observed_x, observed_y); break;
    case kOpenCv: cost = make_reprojection<kOpenCv, 8>(observed_x, observed_y); break;
  }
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
  auto* cost = new ceres::AutoDiffCostFunction<BearingCost, 3, 3, 3, 1>(
      new BearingCost{{bearing_x, bearing_y, bearing_z}});
  problem_->AddResidualBlock(cost, loss, block_ptr(centre), block_ptr(point), block_ptr(scale));
  return num_residual_blocks_++;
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
  options.minimizer_progress_to_stdout = false;
  options.logging_type = ceres::SILENT;
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument("invalid solver options: " + error);

  ceres::Solver::Summary summary;
  ceres::Solve(options, problem_.get(), &summary);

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
