// The cost functions of the Ceres bridge: COLMAP-model reprojection (autodiff reference and the
// analytic twin with exact Jacobians) and GLOMAP's global-positioning bearing terms. Internal to
// ceres_bridge.cc, its only includer (hence the unnamed namespace).
#pragma once

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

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

// Pixel of a camera-frame point and its analytic Jacobians, the same function as
// `ReprojectionCost` (which stays as the reference the bridge's self-check compares against):
// the autodiff version spends most of a bundle-adjustment iteration propagating 14-wide dual
// numbers. Any Jacobian pointer may be null (a constant block).
template <int Model>
struct Projection {
  static constexpr int kNumParams = Model == kSimplePinhole ? 3
                                    : Model == kPinhole    ? 4
                                    : Model == kSimpleRadial ? 4
                                    : Model == kRadial       ? 5
                                                             : 8;

  // Normalized (u, v) → pixel, with d pixel / d(u, v) (row-major 2×2) and d pixel / d params
  // (row-major 2×kNumParams).
  static void pixel(const double* params, double u, double v, double* pix, double* d_uv,
                    double* d_params) {
    const bool one_focal = Model == kSimplePinhole || Model == kSimpleRadial || Model == kRadial;
    const double fx = params[0];
    const double fy = one_focal ? params[0] : params[1];
    const int pp = one_focal ? 1 : 2;
    const double cx = params[pp], cy = params[pp + 1];
    const double u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
    // Distorted (xd, yd), d(xd, yd)/d(u, v) = [a b; c e], and the extra-parameter columns.
    double xd = u, yd = v, a = 1.0, b = 0.0, c = 0.0, e = 1.0;
    double extra_x[4] = {0, 0, 0, 0}, extra_y[4] = {0, 0, 0, 0};
    int num_extra = 0;
    if constexpr (Model == kSimpleRadial || Model == kRadial || Model == kOpenCv) {
      const int k = Model == kOpenCv ? 4 : 3;
      const double k1 = params[k];
      const double k2 = Model == kSimpleRadial ? 0.0 : params[k + 1];
      const double radial = k1 * r2 + k2 * r2 * r2;
      const double radial_d = k1 + 2.0 * k2 * r2;  // d radial / d r2
      xd = u + u * radial;
      yd = v + v * radial;
      a = 1.0 + radial + 2.0 * u2 * radial_d;
      b = 2.0 * uv * radial_d;
      c = b;
      e = 1.0 + radial + 2.0 * v2 * radial_d;
      extra_x[0] = u * r2;
      extra_y[0] = v * r2;
      num_extra = 1;
      if constexpr (Model != kSimpleRadial) {
        extra_x[1] = u * r2 * r2;
        extra_y[1] = v * r2 * r2;
        num_extra = 2;
      }
      if constexpr (Model == kOpenCv) {
        const double p1 = params[6], p2 = params[7];
        xd += 2.0 * p1 * uv + p2 * (r2 + 2.0 * u2);
        yd += 2.0 * p2 * uv + p1 * (r2 + 2.0 * v2);
        a += 2.0 * p1 * v + 6.0 * p2 * u;
        b += 2.0 * p1 * u + 2.0 * p2 * v;
        c += 2.0 * p2 * v + 2.0 * p1 * u;
        e += 2.0 * p2 * u + 6.0 * p1 * v;
        extra_x[2] = 2.0 * uv;
        extra_y[2] = r2 + 2.0 * v2;
        extra_x[3] = r2 + 2.0 * u2;
        extra_y[3] = 2.0 * uv;
        num_extra = 4;
      }
    }
    pix[0] = fx * xd + cx;
    pix[1] = fy * yd + cy;
    if (d_uv != nullptr) {
      d_uv[0] = fx * a;
      d_uv[1] = fx * b;
      d_uv[2] = fy * c;
      d_uv[3] = fy * e;
    }
    if (d_params != nullptr) {
      double* row_x = d_params;
      double* row_y = d_params + kNumParams;
      for (int i = 0; i < kNumParams; ++i) row_x[i] = row_y[i] = 0.0;
      if (one_focal) {
        row_x[0] = xd;
        row_y[0] = yd;
      } else {
        row_x[0] = xd;
        row_y[1] = yd;
      }
      row_x[pp] = 1.0;
      row_y[pp + 1] = 1.0;
      const int first_extra = pp + 2;
      for (int i = 0; i < num_extra; ++i) {
        row_x[first_extra + i] = fx * extra_x[i];
        row_y[first_extra + i] = fy * extra_y[i];
      }
    }
  }
};

// The analytic twin of `ReprojectionCost<Model>`: same residual, exact Jacobians. The rotation is
// q/|q| (as `QuaternionRotatePoint`), so the Jacobian wrt q is that of the unit quaternion times
// the projection (I − q̂q̂ᵀ)/|q|. The intrinsics block may hold `Padding` trailing values that the
// residual ignores (zero Jacobian columns): see `CeresProblem::add_reprojection_residual`.
template <int Model, int Padding>
class AnalyticReprojectionCost
    : public ceres::SizedCostFunction<2, 4, 3, 3, Projection<Model>::kNumParams + Padding> {
 public:
  AnalyticReprojectionCost(double x, double y) : observed_x_(x), observed_y_(y) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    constexpr int N = Projection<Model>::kNumParams;
    const double* q = parameters[0];
    const double* t = parameters[1];
    const double* X = parameters[2];
    const double* params = parameters[3];
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    const double w = q[0] / norm, x = q[1] / norm, y = q[2] / norm, z = q[3] / norm;
    // R from the unit quaternion (w, x, y, z).
    const double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                         2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                         2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    double pc[3];
    for (int r = 0; r < 3; ++r) pc[r] = R[3 * r] * X[0] + R[3 * r + 1] * X[1] + R[3 * r + 2] * X[2] + t[r];
    const double inv_z = 1.0 / pc[2];
    const double u = pc[0] * inv_z, v = pc[1] * inv_z;
    double pix[2], d_uv[4];
    double d_params[2 * N];
    const bool want_params = jacobians != nullptr && jacobians[3] != nullptr;
    Projection<Model>::pixel(params, u, v, pix, jacobians != nullptr ? d_uv : nullptr,
                             want_params ? d_params : nullptr);
    residuals[0] = pix[0] - observed_x_;
    residuals[1] = pix[1] - observed_y_;
    if (jacobians == nullptr) return true;
    // d pixel / d point_cam = d_uv · [1/z 0 −u/z; 0 1/z −v/z].
    double d_pc[6];
    for (int r = 0; r < 2; ++r) {
      const double du = d_uv[2 * r], dv = d_uv[2 * r + 1];
      d_pc[3 * r] = du * inv_z;
      d_pc[3 * r + 1] = dv * inv_z;
      d_pc[3 * r + 2] = -(du * u + dv * v) * inv_z;
    }
    if (want_params) {
      constexpr int width = N + Padding;
      for (int r = 0; r < 2; ++r) {
        for (int i = 0; i < N; ++i) jacobians[3][width * r + i] = d_params[N * r + i];
        for (int i = N; i < width; ++i) jacobians[3][width * r + i] = 0.0;
      }
    }
    if (jacobians[1] != nullptr) {
      for (int i = 0; i < 6; ++i) jacobians[1][i] = d_pc[i];
    }
    if (jacobians[2] != nullptr) {
      for (int r = 0; r < 2; ++r) {
        for (int col = 0; col < 3; ++col) {
          jacobians[2][3 * r + col] = d_pc[3 * r] * R[col] + d_pc[3 * r + 1] * R[3 + col] +
                                      d_pc[3 * r + 2] * R[6 + col];
        }
      }
    }
    if (jacobians[0] != nullptr) {
      // R(u)X = X + 2w (v×X) + 2 v×(v×X) for the unit u = (w, v): its derivative, 3×4.
      const double vx = x, vy = y, vz = z;
      const double cross[3] = {vy * X[2] - vz * X[1], vz * X[0] - vx * X[2], vx * X[1] - vy * X[0]};
      const double vdotx = vx * X[0] + vy * X[1] + vz * X[2];
      const double vv[3] = {vx, vy, vz};
      double J_unit[12];  // row-major 3×4: columns w, x, y, z
      for (int r = 0; r < 3; ++r) {
        J_unit[4 * r] = 2.0 * cross[r];
        for (int col = 0; col < 3; ++col) {
          // −2w [X]× (d(v×X)/dv = −[X]×) + 2((v·X) I + v Xᵀ − 2 X vᵀ).
          double skew = 0.0;  // [X]×[r][col]
          if (r == 0 && col == 1) skew = -X[2];
          if (r == 0 && col == 2) skew = X[1];
          if (r == 1 && col == 0) skew = X[2];
          if (r == 1 && col == 2) skew = -X[0];
          if (r == 2 && col == 0) skew = -X[1];
          if (r == 2 && col == 1) skew = X[0];
          J_unit[4 * r + 1 + col] = -2.0 * w * skew +
                                    2.0 * ((r == col ? vdotx : 0.0) + vv[r] * X[col] - 2.0 * X[r] * vv[col]);
        }
      }
      // Chain with the normalization: d q̂ / d q = (I − q̂ q̂ᵀ)/|q|.
      const double qh[4] = {w, x, y, z};
      double J_q[12];
      for (int r = 0; r < 3; ++r) {
        double dot = 0.0;
        for (int k = 0; k < 4; ++k) dot += J_unit[4 * r + k] * qh[k];
        for (int k = 0; k < 4; ++k) J_q[4 * r + k] = (J_unit[4 * r + k] - dot * qh[k]) / norm;
      }
      for (int r = 0; r < 2; ++r) {
        for (int k = 0; k < 4; ++k) {
          jacobians[0][4 * r + k] = d_pc[3 * r] * J_q[k] + d_pc[3 * r + 1] * J_q[4 + k] +
                                    d_pc[3 * r + 2] * J_q[8 + k];
        }
      }
    }
    return true;
  }

 private:
  double observed_x_;
  double observed_y_;
};

template <int Model, int NumParams>
ceres::CostFunction* make_reprojection_autodiff(double x, double y) {
  return new ceres::AutoDiffCostFunction<ReprojectionCost<Model>, 2, 4, 3, 3, NumParams>(
      new ReprojectionCost<Model>{x, y});
}

template <int Model>
ceres::CostFunction* make_reprojection(double x, double y, int padding = 0) {
  switch (padding) {
    case 0: return new AnalyticReprojectionCost<Model, 0>(x, y);
    case 1: return new AnalyticReprojectionCost<Model, 1>(x, y);
    case 2: return new AnalyticReprojectionCost<Model, 2>(x, y);
    default: throw std::invalid_argument("intrinsics padding " + std::to_string(padding) + " > 2");
  }
}

ceres::CostFunction* make_padded_reprojection(int model_id, double x, double y, int padding) {
  switch (model_id) {
    case kSimplePinhole: return make_reprojection<kSimplePinhole>(x, y, padding);
    case kPinhole: return make_reprojection<kPinhole>(x, y, padding);
    case kSimpleRadial: return make_reprojection<kSimpleRadial>(x, y, padding);
    case kRadial: return make_reprojection<kRadial>(x, y, padding);
    case kOpenCv: return make_reprojection<kOpenCv>(x, y, padding);
    default: throw std::invalid_argument("unknown camera model id " + std::to_string(model_id));
  }
}

ceres::CostFunction* make_reprojection_for(int model_id, double x, double y, bool analytic) {
  switch (model_id) {
    case kSimplePinhole:
      return analytic ? make_reprojection<kSimplePinhole>(x, y)
                      : make_reprojection_autodiff<kSimplePinhole, 3>(x, y);
    case kPinhole:
      return analytic ? make_reprojection<kPinhole>(x, y) : make_reprojection_autodiff<kPinhole, 4>(x, y);
    case kSimpleRadial:
      return analytic ? make_reprojection<kSimpleRadial>(x, y)
                      : make_reprojection_autodiff<kSimpleRadial, 4>(x, y);
    case kRadial:
      return analytic ? make_reprojection<kRadial>(x, y) : make_reprojection_autodiff<kRadial, 5>(x, y);
    case kOpenCv:
      return analytic ? make_reprojection<kOpenCv>(x, y) : make_reprojection_autodiff<kOpenCv, 8>(x, y);
    default: throw std::invalid_argument("unknown camera model id " + std::to_string(model_id));
  }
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

// `BearingCost` with its (linear) Jacobians written out.
class AnalyticBearingCost : public ceres::SizedCostFunction<3, 3, 3, 1> {
 public:
  AnalyticBearingCost(double x, double y, double z) : bearing_{x, y, z} {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* c = parameters[0];
    const double* X = parameters[1];
    const double s = parameters[2][0];
    for (int k = 0; k < 3; ++k) residuals[k] = bearing_[k] - s * (X[k] - c[k]);
    if (jacobians == nullptr) return true;
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) {
        const double d = r == col ? s : 0.0;
        if (jacobians[0] != nullptr) jacobians[0][3 * r + col] = d;
        if (jacobians[1] != nullptr) jacobians[1][3 * r + col] = -d;
      }
      if (jacobians[2] != nullptr) jacobians[2][r] = -(X[r] - c[r]);
    }
    return true;
  }

 private:
  double bearing_[3];
};

// `BearingCost` with its scale s minimized out: r(c, X) = v − s*·(X − c), s* = max(s_min,
// vᵀd/‖d‖²), d = X − c. ‖v − s·d‖² is a convex quadratic in s, so s* is the minimizer over
// s ≥ s_min, and ρ is increasing: min_s ρ(‖r‖²) is this residual's ρ(‖r‖²) (variable projection).
// The Jacobian is the total derivative (s* moves with d; where it is clipped it is constant).
class ProjectedBearingCost : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  ProjectedBearingCost(double x, double y, double z, double min_scale)
      : bearing_{x, y, z}, min_scale_(min_scale) {}

  static double optimal_scale(const double* v, const double* d, double min_scale) {
    const double n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if (!(n2 > 0.0)) return min_scale;
    return std::max(min_scale, (v[0] * d[0] + v[1] * d[1] + v[2] * d[2]) / n2);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* c = parameters[0];
    const double* X = parameters[1];
    const double d[3] = {X[0] - c[0], X[1] - c[1], X[2] - c[2]};
    const double n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    const double a = bearing_[0] * d[0] + bearing_[1] * d[1] + bearing_[2] * d[2];
    const bool clipped = !(n2 > 0.0) || a / n2 <= min_scale_;
    const double s = clipped ? min_scale_ : a / n2;
    for (int k = 0; k < 3; ++k) residuals[k] = bearing_[k] - s * d[k];
    if (jacobians == nullptr) return true;
    // dr/dd = −s I − d (ds/dd)ᵀ, ds/dd = v/‖d‖² − 2a d/‖d‖⁴ (0 where clipped).
    double J[9];
    for (int r = 0; r < 3; ++r) {
      for (int col = 0; col < 3; ++col) {
        double ds = 0.0;
        if (!clipped) ds = bearing_[col] / n2 - 2.0 * a * d[col] / (n2 * n2);
        J[3 * r + col] = -(r == col ? s : 0.0) - d[r] * ds;
      }
    }
    for (int i = 0; i < 9; ++i) {
      if (jacobians[0] != nullptr) jacobians[0][i] = -J[i];
      if (jacobians[1] != nullptr) jacobians[1][i] = J[i];
    }
    return true;
  }

 private:
  double bearing_[3];
  double min_scale_;
};

// Autodiff reference for `ProjectedBearingCost` (the self-check).
struct ProjectedBearingReference {
  double bearing[3];
  double min_scale;

  template <typename T>
  bool operator()(const T* centre, const T* point, T* residual) const {
    T d[3] = {point[0] - centre[0], point[1] - centre[1], point[2] - centre[2]};
    const T n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    T s = (T(bearing[0]) * d[0] + T(bearing[1]) * d[1] + T(bearing[2]) * d[2]) / n2;
    if (s < T(min_scale)) s = T(min_scale);
    for (int k = 0; k < 3; ++k) residual[k] = T(bearing[k]) - s * d[k];
    return true;
  }
};

}  // namespace
}  // namespace glomesh
