/** \file
 * \brief The paper's slope comparison (§III.b, Fig. 7): the angle between the line through the
 * local map's two representative points and the line through the two robot scan points nearest
 * to them, the scan already expressed in the sensor frame.
 */
#pragma once

#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

struct SlopeComparisonParams {
  /** A representative point with no scan point within this distance (m) gives no measurement. */
  double max_association_distance = 1.5;
  /** The two scan points must be at least this far apart (m), else the line is undefined. */
  double min_separation = 0.3;
  /** Re-associations after rotating the scan about the sensor by the slope found so far
   * (1 = the paper's single comparison). Later iterations pick the scan points that correspond
   * to the representative points once the angle is compensated, which removes the bias of
   * pairing a rotated scan by nearest points. */
  int iterations = 4;
  /** Stop iterating when the correction falls below this (rad). */
  double tolerance = 1e-4;
};

enum class SlopeStatus { kOk = 0, kNoRepresentativePoints, kNoScanPointNear, kDegenerate };
const char* toString(SlopeStatus s);

struct SlopeResult {
  SlopeStatus status = SlopeStatus::kNoRepresentativePoints;
  /** Slope of the map line minus slope of the scan line (rad, wrapped): rotating the scan by
   * +diff about the sensor origin aligns it with the map, i.e. a sensor pose whose yaw is too
   * large by d gives diff = +d. Only meaningful when ok(). */
  double diff = 0.0;
  Point2 s1, s2;             ///< scan points paired with p1, p2 (first association, sensor frame)
  double assoc_dist1 = 0.0;  ///< |s1 - p1| at the first association
  double assoc_dist2 = 0.0;
  /** Largest distance between a representative point and its paired scan point after the
   * last iteration (rotation compensated): large = the pairing is wrong (a representative
   * point out of the robot's view, another structure taken for it). */
  double final_assoc_dist = 0.0;
  bool ok() const { return status == SlopeStatus::kOk; }
};

/** \brief Slope difference for one scan (points in the sensor frame). Never returns NaN. */
SlopeResult compareSlope(const RepresentativePoints& rep, const std::vector<Point2>& scan_in_sensor,
                         const SlopeComparisonParams& p = {});

}  // namespace ispace_mapshare
