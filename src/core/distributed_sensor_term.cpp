#include "ispace_mapshare/core/distributed_sensor_term.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace ispace_mapshare {

namespace {
// Mean over the points inside the local map of -0.5 (d / sigma)^2, d = distance to the structure
// (point-to-line where the static cell has a normal), capped.
double structureFieldLogLik(const LocalMap& map, const std::vector<Point2>& local, const DistributedSensorTermParams& p) {
  double sum = 0.0;
  int n = 0;
  const double cap = p.field_max_distance;
  for (const Point2& q : local) {
    const int idx = map.cellIndex(q);
    if (idx < 0 || !map.observed(idx)) continue;
    double d = cap;
    if (const StaticCell* c = map.nearestStatic(q)) {
      const double dx = q.x - c->centroid.x, dy = q.y - c->centroid.y;
      d = (c->normal.x != 0.0 || c->normal.y != 0.0) ? std::fabs(c->normal.x * dx + c->normal.y * dy)
                                                     : std::hypot(dx, dy);
      d = std::min(d, cap);
    }
    sum += -0.5 * (d / p.field_sigma) * (d / p.field_sigma);
    ++n;
  }
  return n ? sum / n : 0.0;
}
}  // namespace

double distributedSensorLogLikelihood(const std::vector<SharedSensor>& sensors,
                                      const std::vector<Point2>& scan_in_base,
                                      const Pose2& robot_pose,
                                      const DistributedSensorTermParams& p) {
  if (scan_in_base.empty()) return 0.0;
  const int dec = std::max(1, p.decimation);
  thread_local std::vector<Point2> local;
  double ll = 0.0;
  for (const SharedSensor& s : sensors) {
    if (!(s.confidence > 0.0) || !s.map) continue;
    // base_link -> map -> sensor, once per sensor: T = sensor^-1 (+) robot.
    const Pose2 T = s.pose.inverse().compose(robot_pose);
    const double c = std::cos(T.yaw), sn = std::sin(T.yaw);
    local.clear();
    for (size_t i = 0; i < scan_in_base.size(); i += dec) {
      const Point2& q = scan_in_base[i];
      local.push_back({T.x + c * q.x - sn * q.y, T.y + sn * q.x + c * q.y});
    }
    ComparisonParams cp = p.comparison;
    cp.count_only = cp.count_only || !s.slope_term;
    double term = compareScan(*s.map, local, cp).loglik;
    if (s.slope_term && p.field_weight > 0.0) term += p.field_weight * structureFieldLogLik(*s.map, local, p);
    ll += s.confidence * term;
  }
  return ll;
}

std::vector<SharedSensor> sensorsInRange(const std::vector<SharedSensor>& all,
                                         const Pose2& robot) {
  std::vector<SharedSensor> out;
  for (const SharedSensor& s : all)
    if (s.map && s.confidence > 0.0 && std::hypot(robot.x - s.pose.x, robot.y - s.pose.y) <= s.range)
      out.push_back(s);
  return out;
}

double sensorConfidence(const Eigen::Matrix3d& cov, bool seen, double sigma_ref, double lever) {
  if (!seen || !cov.allFinite()) return 0.0;
  const double v = std::max(0.0, cov(0, 0)) + std::max(0.0, cov(1, 1)) +
                   lever * lever * std::max(0.0, cov(2, 2));
  return sigma_ref * sigma_ref / (sigma_ref * sigma_ref + v);
}

}  // namespace ispace_mapshare
