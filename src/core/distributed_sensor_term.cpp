#include "ispace_mapshare/core/distributed_sensor_term.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

namespace ispace_mapshare {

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
    double term = 0.0;
    if (s.slope_term) {
      const SlopeResult sr = compareSlope(s.map->representativePoints(), local, p.slope);
      term = sr.ok() && sr.final_assoc_dist <= p.slope_max_pairing_distance
                 ? std::max(p.slope_outlier_loglik,
                            -0.5 * (sr.diff / p.slope_sigma) * (sr.diff / p.slope_sigma))
                 : p.slope_miss_loglik;
    }
    const CorrespondenceResult cr = countCorrespondences(*s.map, local, p.correspondence);
    term += p.match_weight *
            correspondenceScore(cr, local.size(), s.slope_term ? p.conflict_weight : 0.0);
    ll += s.confidence * term;
  }
  return ll;
}

double sensorConfidence(const Eigen::Matrix3d& cov, bool seen, double sigma_ref, double lever) {
  if (!seen || !cov.allFinite()) return 0.0;
  const double v = std::max(0.0, cov(0, 0)) + std::max(0.0, cov(1, 1)) +
                   lever * lever * std::max(0.0, cov(2, 2));
  return sigma_ref * sigma_ref / (sigma_ref * sigma_ref + v);
}

}  // namespace ispace_mapshare
