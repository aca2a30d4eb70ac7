#include "ispace_mapshare/core/scan_alignment.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "ispace_mapshare/core/normal_equations.h"

namespace ispace_mapshare {

AlignmentResult alignToLocalMap(const LocalMap& map, const std::vector<Point2>& all,
                                const Pose2& initial, const AlignmentParams& p) {
  std::vector<Point2> thinned;
  if (p.max_points > 0 && all.size() > p.max_points) {
    const size_t k = (all.size() + p.max_points - 1) / p.max_points;
    thinned.reserve(all.size() / k + 1);
    for (size_t i = 0; i < all.size(); i += k) thinned.push_back(all[i]);
  }
  const std::vector<Point2>& world = thinned.empty() ? all : thinned;
  AlignmentResult res;
  res.pose = initial;
  std::vector<Point2> local;
  const int iters = std::max(1, p.iterations);
  for (int it = 0; it < iters; ++it) {
    const double t = iters > 1 ? static_cast<double>(it) / (iters - 1) : 1.0;
    const double maxd = p.max_distance + t * (p.final_max_distance - p.max_distance);
    const double maxd2 = maxd * maxd;
    transformPoints(res.pose.inverse(), world, local);
    NormalEquations3 eq;
    int n = 0;
    double sse = 0.0;
    auto addResidual = [&](double r, double j0, double j1, double j2) {
      const double a = std::fabs(r);
      eq.add(a <= p.huber ? 1.0 : p.huber / a, j0, j1, j2, r);
    };
    for (const auto& q : local) {
      const StaticCell* c = map.nearestStatic(q);
      if (!c) continue;
      const double dx = q.x - c->centroid.x, dy = q.y - c->centroid.y;
      if (dx * dx + dy * dy > maxd2) continue;
      // Increment A = (tx, ty, th) applied to local points: q' = R(th) q + t.
      if (c->normal.x != 0.0 || c->normal.y != 0.0) {
        const double r = c->normal.x * dx + c->normal.y * dy;
        addResidual(r, c->normal.x, c->normal.y, c->normal.x * -q.y + c->normal.y * q.x);
        sse += r * r;
      } else {
        addResidual(dx, 1.0, 0.0, -q.y);
        addResidual(dy, 0.0, 1.0, q.x);
        sse += dx * dx + dy * dy;
      }
      ++n;
    }
    res.inliers = n;
    res.rms = n > 0 ? std::sqrt(sse / n) : 0.0;
    if (n < p.min_inliers) break;
    const Eigen::Matrix3d H = eq.H() + 1e-6 * Eigen::Matrix3d::Identity();
    Eigen::Vector3d d = -H.ldlt().solve(eq.g());
    if (!d.allFinite()) break;
    const double sxy = std::hypot(d(0), d(1));
    if (sxy > p.max_step_xy) d.head<2>() *= p.max_step_xy / sxy;
    d(2) = std::clamp(d(2), -p.max_step_yaw, p.max_step_yaw);
    // Points in the sensor frame were moved by A; the sensor pose becomes pose (+) A^-1.
    const Pose2 A{d(0), d(1), d(2)};
    res.pose = res.pose.compose(A.inverse());
    res.updated = true;
    if (sxy < 1e-5 && std::fabs(d(2)) < 1e-6 && t > 0.5) break;
  }
  return res;
}

}  // namespace ispace_mapshare
