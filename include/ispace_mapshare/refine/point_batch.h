/** \file
 * \brief The joint refinement's point correspondences between two poses as one Ceres residual
 * block, each correspondence robust on its own, with analytic Jacobians.
 *
 * One block per keyframe pair (or per sensor and keyframe) instead of one per point: Ceres'
 * cost per residual block (bookkeeping, the robust loss' corrector, evaluation checks, the
 * problem's construction and destruction) was most of the refinement's time with one block per
 * point (measured on the paper scenario: 25-45 k blocks per solve). Ceres applies a loss
 * function to a whole block, so the Cauchy loss is applied here to each correspondence:
 * its residual r (1 or 2 values, squared norm s) is returned as sqrt(rho(s) / s) r, which makes
 * the block's cost the sum of rho(s) over its correspondences, the same cost (and gradient) as
 * one block per point with the loss; only the Gauss-Newton approximation of the Hessian differs.
 * RobustBatchCost does the same for any small cost functions on the same parameter blocks;
 * FootprintBatchCost is the returns of one detection of the robot, analytic.
 */
#pragma once

#include <ceres/cost_function.h>

#include <memory>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/robot_detection.h"

namespace ispace_mapshare {

/** A point \a p of frame B seen from frame A against \a m of A: along the normal \a n
 * (point-to-line, one residual) or, with n = (0, 0), both coordinates (point-to-point). */
struct PointCorrespondence {
  Point2 p, m, n;
  double inv_sigma = 1.0;
  bool line() const { return n.x != 0.0 || n.y != 0.0; }
};

/** \brief Whether point \a a seen from \a va (with \a na, the normal of its line pointing to
 * the side it was seen from, or (0, 0) = none) and point \a b seen from \a vb (likewise \a nb)
 * can be one surface seen from one side, all in one frame: normals within the angle whose cosine
 * is \a cos_max_normal_angle (the matching loops take it once, not once per point). The two
 * faces of a thin wall are not the same surface: a sensor in a room sees its
 * inside, the robot in the corridor its outside (measured: a room sensor pulled 0.9 deg by its
 * 0.1 m front wall). Where a normal is missing (a wall's end, a corner, a pillar), the other
 * observer must be on the side the normal faces, and with neither the two lines of sight must
 * be within 90 deg (measured: the robot's returns on the outer corners of a room's front wall
 * matched to the room sensor's inner corners, 0.1 m apart, pulled it 0.8-1.1 deg). */
inline bool sameSurface(const Point2& a, const Point2& na, const Point2& va, const Point2& b,
                        const Point2& nb, const Point2& vb, double cos_max_normal_angle) {
  const bool has_a = na.x != 0.0 || na.y != 0.0, has_b = nb.x != 0.0 || nb.y != 0.0;
  if (has_a && has_b) return na.x * nb.x + na.y * nb.y >= cos_max_normal_angle;
  if (has_a) return na.x * (vb.x - a.x) + na.y * (vb.y - a.y) > 0.0;
  if (has_b) return nb.x * (va.x - b.x) + nb.y * (va.y - b.y) > 0.0;
  return (a.x - va.x) * (b.x - vb.x) + (a.y - va.y) * (b.y - vb.y) > 0.0;
}

/** \brief Parameters: pose A (x, y, yaw), pose B (x, y, yaw), both in one common frame. */
class PointBatchCost final : public ceres::CostFunction {
 public:
  /** \param cauchy_scale the Cauchy loss' scale on the whitened residual (<= 0: plain least
   * squares). */
  PointBatchCost(std::vector<PointCorrespondence> corr, double cauchy_scale);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;
  size_t size() const { return corr_.size(); }

 private:
  std::vector<PointCorrespondence> corr_;
  double a2_;  ///< the loss scale squared; 0: no loss
};

/** \brief Cost functions with the same parameter blocks (at most 4 blocks of at most 6, and at
 * most 4 residuals each: else std::invalid_argument) as one block, the Cauchy loss applied to
 * each one's residuals. Owns them. */
class RobustBatchCost final : public ceres::CostFunction {
 public:
  static constexpr int kMaxBlocks = 4, kMaxBlockSize = 6, kMaxResiduals = 4;
  RobustBatchCost(std::vector<std::unique_ptr<ceres::CostFunction>> parts, double cauchy_scale);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  std::vector<std::unique_ptr<ceres::CostFunction>> parts_;
  double a2_;
};

/** \brief The returns of one detection of the robot on its footprint's outline (the residuals
 * of FootprintResidual in refine/robot_target.h, one per return, each robust on its own), with
 * analytic Jacobians. Parameters: the sensor's pose (x, y, yaw, map frame) and the clock offset
 * dt (s): the robot at \a robot + \a velocity x dt. The outline's nearest side is chosen on the
 * values, as in FootprintResidual. */
class FootprintBatchCost final : public ceres::CostFunction {
 public:
  /** \param fp must outlive the cost. \param cauchy_scale as PointBatchCost's. */
  FootprintBatchCost(std::vector<Point2> returns, const Pose2& robot, const Pose2& velocity,
                     const RobotFootprint* fp, double inv_sigma, double cauchy_scale);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  std::vector<Point2> p_;
  Pose2 r_, v_;
  const RobotFootprint* fp_;
  double w_, a2_;
};

/** \brief The per-correspondence Cauchy loss of PointBatchCost, in place: residuals \a r (\a d
 * values, whitened) become sqrt(rho(s) / s) r and each Jacobian block \a jac[b] (d x cols[b],
 * row-major; null: skipped) its derivative. \a a2: the loss scale squared (0: unchanged). */
void robustify(double a2, int d, double* r, double* const* jac, const int* cols, int blocks);

}  // namespace ispace_mapshare
