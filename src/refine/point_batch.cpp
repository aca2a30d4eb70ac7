#include "ispace_mapshare/refine/point_batch.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "ispace_mapshare/refine/robot_target.h"

namespace ispace_mapshare {

PointBatchCost::PointBatchCost(std::vector<PointCorrespondence> corr, double cauchy_scale)
    : corr_(std::move(corr)), a2_(cauchy_scale > 0.0 ? cauchy_scale * cauchy_scale : 0.0) {
  int n = 0;
  for (const PointCorrespondence& c : corr_) n += c.line() ? 1 : 2;
  set_num_residuals(n);
  mutable_parameter_block_sizes()->push_back(3);
  mutable_parameter_block_sizes()->push_back(3);
}

bool PointBatchCost::Evaluate(double const* const* parameters, double* residuals,
                              double** jacobians) const {
  const double* a = parameters[0];
  const double* b = parameters[1];
  const double ca = std::cos(a[2]), sa = std::sin(a[2]);
  const double cb = std::cos(b[2]), sb = std::sin(b[2]);
  double* ja = jacobians ? jacobians[0] : nullptr;
  double* jb = jacobians ? jacobians[1] : nullptr;
  const bool jac = ja || jb;
  int row = 0;
  for (const PointCorrespondence& c : corr_) {
    // q = R(a)^T (R(b) p + t_b - t_a) - m: p in A's frame, minus its match.
    const double rbx = cb * c.p.x - sb * c.p.y, rby = sb * c.p.x + cb * c.p.y;
    const double dx = rbx + b[0] - a[0], dy = rby + b[1] - a[1];
    const double ux = ca * dx + sa * dy, uy = -sa * dx + ca * dy;
    // dq / d(a_x, a_y, a_yaw, b_x, b_y, b_yaw), columns of the 2 x 6 Jacobian.
    const double jq[2][6] = {{-ca, -sa, uy, ca, sa, -ca * rby + sa * rbx},
                             {sa, -ca, -ux, -sa, ca, sa * rby + ca * rbx}};
    const int d = c.line() ? 1 : 2;
    double r[2], j[2][6];
    if (d == 1) {
      r[0] = c.inv_sigma * (c.n.x * (ux - c.m.x) + c.n.y * (uy - c.m.y));
      for (int k = 0; k < 6; ++k) j[0][k] = c.inv_sigma * (c.n.x * jq[0][k] + c.n.y * jq[1][k]);
    } else {
      r[0] = c.inv_sigma * (ux - c.m.x);
      r[1] = c.inv_sigma * (uy - c.m.y);
      for (int k = 0; k < 6; ++k) {
        j[0][k] = c.inv_sigma * jq[0][k];
        j[1][k] = c.inv_sigma * jq[1][k];
      }
    }
    double* const rows[1] = {&j[0][0]};  // d x 6, row-major
    const int cols[1] = {6};
    robustify(a2_, d, r, rows, cols, 1);
    for (int q = 0; q < d; ++q, ++row) {
      residuals[row] = r[q];
      if (!jac) continue;
      for (int k = 0; k < 3; ++k) {
        if (ja) ja[row * 3 + k] = j[q][k];
        if (jb) jb[row * 3 + k] = j[q][k + 3];
      }
    }
  }
  return true;
}

void robustify(double a2, int d, double* r, double* const* jac, const int* cols, int blocks) {
  double s = 0.0;
  for (int q = 0; q < d; ++q) s += r[q] * r[q];
  if (a2 <= 0.0 || s <= 1e-18) return;
  // r~ = f(s) r, f = sqrt(rho(s) / s), rho(s) = a2 log(1 + s / a2): dr~ = f J + 2 f'(s) r (r^T J).
  const double rho = a2 * std::log1p(s / a2), rho1 = 1.0 / (1.0 + s / a2);
  const double f = std::sqrt(rho / s), fp = (rho1 * s - rho) / (2.0 * s * s * f);
  for (int b = 0; b < blocks; ++b) {
    double* J = jac[b];
    if (!J) continue;
    for (int k = 0; k < cols[b]; ++k) {
      double rtj = 0.0;
      for (int q = 0; q < d; ++q) rtj += r[q] * J[q * cols[b] + k];
      for (int q = 0; q < d; ++q) J[q * cols[b] + k] = f * J[q * cols[b] + k] + 2.0 * fp * r[q] * rtj;
    }
  }
  for (int q = 0; q < d; ++q) r[q] *= f;
}

FootprintBatchCost::FootprintBatchCost(std::vector<Point2> returns, const Pose2& robot,
                                       const Pose2& velocity, const RobotFootprint* fp,
                                       double inv_sigma, double cauchy_scale)
    : p_(std::move(returns)),
      r_(robot),
      v_(velocity),
      fp_(fp),
      w_(inv_sigma),
      a2_(cauchy_scale > 0.0 ? cauchy_scale * cauchy_scale : 0.0) {
  set_num_residuals(static_cast<int>(p_.size()));
  mutable_parameter_block_sizes()->push_back(3);
  mutable_parameter_block_sizes()->push_back(1);
}

bool FootprintBatchCost::Evaluate(double const* const* parameters, double* residuals,
                                  double** jacobians) const {
  const double* s = parameters[0];
  double* js = jacobians ? jacobians[0] : nullptr;
  double* jt = jacobians ? jacobians[1] : nullptr;
  const FootprintFrame f(r_, v_, {s[0], s[1], s[2]}, parameters[1][0], *fp_);
  for (size_t k = 0; k < p_.size(); ++k) {
    if (!js && !jt) {
      double r = w_ * f.distance(p_[k]);
      robustify(a2_, 1, &r, nullptr, nullptr, 0);
      residuals[k] = r;
      continue;
    }
    double grad[4];
    double r = w_ * f.distance(p_[k], grad, w_);
    double js_row[3], jt_row[1];
    for (int i = 0; i < 3; ++i) js_row[i] = grad[i];
    jt_row[0] = grad[3];
    double* const rows[2] = {js_row, jt_row};
    const int cols[2] = {3, 1};
    robustify(a2_, 1, &r, rows, cols, 2);
    residuals[k] = r;
    if (js) std::copy(js_row, js_row + 3, js + 3 * k);
    if (jt) jt[k] = jt_row[0];
  }
  return true;
}

RobustBatchCost::RobustBatchCost(std::vector<std::unique_ptr<ceres::CostFunction>> parts,
                                 double cauchy_scale)
    : parts_(std::move(parts)), a2_(cauchy_scale > 0.0 ? cauchy_scale * cauchy_scale : 0.0) {
  int n = 0;
  for (const auto& p : parts_) {
    if (p->num_residuals() > kMaxResiduals ||
        p->parameter_block_sizes() != parts_.front()->parameter_block_sizes())
      throw std::invalid_argument("RobustBatchCost: parts of different shapes or too large");
    n += p->num_residuals();
  }
  set_num_residuals(n);
  if (parts_.empty()) return;
  *mutable_parameter_block_sizes() = parts_.front()->parameter_block_sizes();
  if (parameter_block_sizes().size() > kMaxBlocks)
    throw std::invalid_argument("RobustBatchCost: too many parameter blocks");
  for (int32_t c : parameter_block_sizes())
    if (c > kMaxBlockSize) throw std::invalid_argument("RobustBatchCost: parameter block too large");
}

bool RobustBatchCost::Evaluate(double const* const* parameters, double* residuals,
                               double** jacobians) const {
  const std::vector<int32_t>& sizes = parameter_block_sizes();
  const int blocks = static_cast<int>(sizes.size());
  int cols[kMaxBlocks];
  double local[kMaxBlocks][kMaxResiduals * kMaxBlockSize];
  double* jl[kMaxBlocks];
  for (int b = 0; b < blocks; ++b) {
    cols[b] = sizes[b];
    jl[b] = jacobians && jacobians[b] ? local[b] : nullptr;
  }
  int row = 0;
  for (const auto& p : parts_) {
    const int d = p->num_residuals();
    if (!p->Evaluate(parameters, residuals + row, jacobians ? jl : nullptr)) return false;
    robustify(a2_, d, residuals + row, jl, cols, blocks);
    for (int b = 0; b < blocks; ++b)
      if (jl[b]) std::copy(jl[b], jl[b] + d * cols[b], jacobians[b] + row * cols[b]);
    row += d;
  }
  return true;
}

}  // namespace ispace_mapshare
