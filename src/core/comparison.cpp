#include "ispace_mapshare/core/comparison.h"

#include <algorithm>

namespace ispace_mapshare {

double slopeLogLikelihood(const SlopeResult& s, const ComparisonParams& p) {
  if (!s.ok() || s.final_assoc_dist > p.slope_max_pairing_distance) return p.slope_miss_loglik;
  const double z = s.diff / p.slope_sigma;
  return std::max(p.slope_outlier_loglik, -0.5 * z * z);
}

Comparison compareScan(const LocalMap& map, const std::vector<Point2>& scan_in_sensor,
                       const ComparisonParams& p) {
  Comparison c;
  if (!p.count_only) {
    c.slope = compareSlope(map.representativePoints(), scan_in_sensor, p.slope);
    c.loglik += slopeLogLikelihood(c.slope, p);
  }
  c.cells = countCorrespondences(map, scan_in_sensor, p.correspondence);
  c.score = correspondenceScore(c.cells, scan_in_sensor.size(),
                                p.count_only ? 0.0 : p.conflict_weight);
  c.loglik += p.match_weight * c.score;
  return c;
}

}  // namespace ispace_mapshare
