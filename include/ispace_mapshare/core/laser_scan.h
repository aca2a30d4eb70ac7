/** \file
 * \brief A ROS-free 2D laser scan (same conventions as sensor_msgs/LaserScan) and its validation.
 */
#pragma once

#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief One planar scan. Beam i points at angle_min + i * angle_increment in the sensor frame. */
struct LaserScan2D {
  double stamp = 0.0;  ///< seconds
  double angle_min = 0.0;
  double angle_max = 0.0;
  double angle_increment = 0.0;
  double range_min = 0.0;
  double range_max = 0.0;
  std::vector<float> ranges;  ///< +Inf = no return (REP 117), NaN = invalid beam
};

/** \brief Why a scan was rejected. kOk means usable. */
enum class ScanError {
  kOk = 0,
  kEmpty,                  ///< no ranges at all
  kNonFiniteHeader,        ///< an angle or range limit is NaN/Inf
  kZeroIncrement,          ///< angle_increment == 0
  kInconsistentIncrement,  ///< sign of increment disagrees with angle_max - angle_min
  kSizeMismatch,           ///< ranges.size() disagrees with the angle span / increment
  kNegativeRangeLimits,    ///< range_min or range_max < 0
  kInvertedRangeLimits,    ///< range_min >= range_max
  kAllNaN,                 ///< every beam is NaN
  kTooFewBeams,            ///< fewer than 2 beams or angle_min == angle_max (MRPT asserts on it)
};

/** \brief Human-readable reason for a ScanError (stable text, used in warnings). */
const char* toString(ScanError e);

/** \brief Pure validation of a scan's header and contents; does not modify the scan.
 *
 * Individual NaN beams, beams below range_min and -Inf are tolerated (they are skipped by
 * scanToPoints); only a scan that cannot be interpreted at all is rejected.
 */
ScanError validateScan(const LaserScan2D& scan);

/** \brief Number of beams implied by the header: round((max - min) / inc) + 1. */
int expectedBeamCount(const LaserScan2D& scan);

/** \brief Converts valid returns (range_min <= r <= min(range_max, max_range)) to points in the
 * sensor frame, then maps them by \a sensor_pose. NaN, +-Inf and out-of-limit beams are skipped.
 * \param decimation keep every n-th beam (>= 1). */
std::vector<Point2> scanToPoints(const LaserScan2D& scan, const Pose2& sensor_pose = Pose2{},
                                 double max_range = 1e9, int decimation = 1);

}  // namespace ispace_mapshare
