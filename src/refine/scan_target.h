/** \file
 * \brief Internal to src/refine: a robot scan as a matching target (its points, the normals of
 * their lines, a grid for the nearest one), shared by the joint refinement and the
 * localisation of the scans between its keyframes.
 */
#pragma once

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "detail.h"
#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/refine/joint_refinement.h"

namespace ispace_mapshare {
namespace refine_detail {

/** \a n, or -n, whichever points from \a at towards \a viewer: the side a surface was seen from. */
inline Point2 facing(const Point2& n, const Point2& at, const Point2& viewer) {
  return n.x * (viewer.x - at.x) + n.y * (viewer.y - at.y) >= 0.0 ? n : Point2{-n.x, -n.y};
}

/** (m) The cells of a target's grid, whatever the gates (PointGrid searches rings of them). */
constexpr double kTargetCell = 0.1;

/** A keyframe scan as a matching target: every point with the normal of its line (or none). */
struct ScanTarget {
  std::vector<Point2> points, normals;
  std::vector<size_t> sources;         ///< indices used as sources against other keyframes
  std::vector<size_t> sensor_sources;  ///< ... against the sensors' local maps
  refine_detail::PointGrid grid;  ///< the points with a normal

  /** Every point with its normal, the sources, the grid: a target (and a source). */
  void build(const std::vector<Point2>& pts, const JointRefineParams& p) {
    sources = evenly(pts.size(), p.points_per_scan);
    sensor_sources = evenly(pts.size(), p.sensor_points_per_scan);
    computeNormals(pts, p, nullptr);
    grid = refine_detail::PointGrid(kTargetCell);
    for (size_t k = 0; k < pts.size(); ++k)
      if (normals[k].x != 0.0 || normals[k].y != 0.0) grid.add(pts[k], static_cast<int>(k));
    grid.build();
  }

  /** The points, the sources and their normals only: a source, never a target (no grid). */
  void buildSources(const std::vector<Point2>& pts, const JointRefineParams& p) {
    sources = evenly(pts.size(), p.points_per_scan);
    sensor_sources.clear();
    computeNormals(pts, p, &sources);
  }

  /** Nearest point with a normal within \a gate of q, or -1. */
  int nearest(const Point2& q, double gate) const { return grid.nearest(q, gate); }

 private:
  /** The normal of each point's line (of the points \a only, when given; (0, 0) elsewhere). */
  void computeNormals(const std::vector<Point2>& pts, const JointRefineParams& p,
                      const std::vector<size_t>* only) {
    points = pts;
    normals.assign(pts.size(), Point2{0, 0});
    const double r2 = p.normal_radius * p.normal_radius;
    // Each neighbourhood's mean and scatter from prefix sums (x, y, xx, xy, yy), about the
    // scan's first point (no cancellation at 30 m): a window of 60 points at 1 m had been summed
    // point by point for each of its points.
    const size_t n = pts.size();
    std::vector<std::array<double, 5>> sum(n + 1, {0, 0, 0, 0, 0});
    const Point2 o = n ? pts[0] : Point2{0, 0};
    for (size_t k = 0; k < n; ++k) {
      const double x = pts[k].x - o.x, y = pts[k].y - o.y;
      const std::array<double, 5> v{x, y, x * x, x * y, y * y};
      for (int q = 0; q < 5; ++q) sum[k + 1][q] = sum[k][q] + v[q];
    }
    const auto normal = [&](size_t k) {
      size_t lo = k, hi = k;
      while (lo > 0 && dist2(pts[lo - 1], pts[k]) < r2) --lo;
      while (hi + 1 < n && dist2(pts[hi + 1], pts[k]) < r2) ++hi;
      if (hi - lo < 2) return;
      const double m = static_cast<double>(hi - lo + 1);
      std::array<double, 5> s;
      for (int q = 0; q < 5; ++q) s[q] = (sum[hi + 1][q] - sum[lo][q]) / m;
      Eigen::Matrix2d c;
      c << s[2] - s[0] * s[0], s[3] - s[0] * s[1], s[3] - s[0] * s[1], s[4] - s[1] * s[1];
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es;
      es.computeDirect(c);
      if (std::sqrt(std::max(0.0, es.eigenvalues()(0))) > p.max_line_rms) return;
      // Towards the scan's origin (the robot): the side the surface was seen from.
      normals[k] = facing({es.eigenvectors()(0, 0), es.eigenvectors()(1, 0)}, pts[k], {0, 0});
    };
    if (only)
      for (const size_t k : *only) normal(k);
    else
      for (size_t k = 0; k < n; ++k) normal(k);
  }
};

}  // namespace refine_detail
}  // namespace ispace_mapshare
