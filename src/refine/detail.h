/** \file
 * \brief Internal to src/refine: parameter checks, evenly spread subsets, and the Gauss-Newton
 * information (J^T J) of some residual blocks of a Ceres problem about a few scalar parameters
 * (the sensor's pose and its clock offset).
 */
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/parallel.h"
#include "ispace_mapshare/core/point_grid.h"

namespace ispace_mapshare {
namespace refine_detail {

/** \brief Throws std::invalid_argument "<what>: <name> must be finite and > 0" unless \a v is. */
inline void requirePositive(const char* what, double v, const char* name) {
  if (!(v > 0.0) || !std::isfinite(v))
    throw std::invalid_argument(std::string(what) + ": " + name + " must be finite and > 0");
}

/** \brief \a threads for Ceres: at most this machine's cores (more, Ceres logs a warning to
 * stderr at every solve and uses its maximum anyway), at least 1. */
inline int solverThreads(int threads) { return std::clamp(threads, 1, hardwareThreads()); }

/** \brief Solver options for a pose graph or path (sparse normal equations, \a threads, silent):
 * Eigen's sparse Cholesky where Ceres has it. On the paper scenario's path (141 keyframes, 700
 * blocks) its linear solves took 0.037 s of the refinement's 0.061 s with SuiteSparse, to the
 * same poses and calibration byte for byte. */
inline ceres::Solver::Options sparseOptions(int max_iterations, int threads) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE))
    so.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  so.max_num_iterations = max_iterations;
  so.num_threads = solverThreads(threads);
  so.logging_type = ceres::SILENT;
  return so;
}

/** \brief Up to \a n indices of [0, size), evenly spread (n < 1 counts as 1). */
inline std::vector<size_t> evenly(size_t size, int n) {
  std::vector<size_t> out;
  const double step =
      std::max(1.0, static_cast<double>(size) / static_cast<double>(std::max(1, n)));
  for (double f = 0; f < static_cast<double>(size); f += step)
    out.push_back(static_cast<size_t>(f));
  return out;
}

/** \brief J^T J over \a params (4 scalars at most, in order; unused rows stay 0) for \a blocks
 * (empty = every residual block); \a residuals receives the residuals. */
inline Eigen::Matrix4d information(ceres::Problem& problem, const std::vector<double*>& params,
                                   const std::vector<ceres::ResidualBlockId>& blocks,
                                   std::vector<double>& residuals) {
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = params;
  eo.residual_blocks = blocks;
  double cost = 0;
  ceres::CRSMatrix jac;
  problem.Evaluate(eo, &cost, &residuals, nullptr, &jac);
  Eigen::Matrix4d h = Eigen::Matrix4d::Zero();
  for (int row = 0; row < jac.num_rows; ++row) {
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    for (int q = jac.rows[row]; q < jac.rows[row + 1]; ++q) g(jac.cols[q]) = jac.values[q];
    h += g * g.transpose();
  }
  return h;
}

/** \brief The std-dev of an odometry reading over \a lin metres and \a ang rad: \a a_lin per metre
 * plus \a a_ang per radian (MRPT's Thrun model's pairs), at least \a floor_std. */
inline double odomStd(double a_lin, double a_ang, double lin, double ang, double floor_std) {
  return std::max(floor_std, a_lin * lin + a_ang * std::abs(ang));
}

using ispace_mapshare::PointGrid;  // (core/point_grid.h)

/** \brief Poses \a a and \a b's relative pose in a's frame against (zx, zy, zyaw), in units of
 * the std-devs (1 / wxy, 1 / wyaw). */
template <typename T, typename Z>
void relativePoseError(const T* a, const T* b, const Z& zx, const Z& zy, const Z& zyaw,
                       double wxy, double wyaw, T* r) {
  using std::atan2;
  using std::cos;
  using std::sin;
  const T ca = cos(a[2]), sa = sin(a[2]);
  const T dx = b[0] - a[0], dy = b[1] - a[1];
  r[0] = (ca * dx + sa * dy - zx) * wxy;
  r[1] = (-sa * dx + ca * dy - zy) * wxy;
  const T e = b[2] - a[2] - zyaw;
  r[2] = atan2(sin(e), cos(e)) * wyaw;
}

/** \brief A relative pose between keyframes i and j (odometry, a loop closure): their relative
 * pose in i's frame against the measured \a z, in units of its std-devs. */
struct RelativePoseResidual {
  RelativePoseResidual(const Pose2& z, double inv_xy, double inv_yaw)
      : z_(z), wxy_(inv_xy), wy_(inv_yaw) {}
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    relativePoseError(a, b, z_.x, z_.y, z_.yaw, wxy_, wy_, r);
    return true;
  }
  Pose2 z_;
  double wxy_, wy_;
};

}  // namespace refine_detail
}  // namespace ispace_mapshare
