#include "ispace_mapshare/core/laser_scan.h"

#include <algorithm>
#include <cmath>

namespace ispace_mapshare {

const char* toString(ScanError e) {
  switch (e) {
    case ScanError::kOk:
      return "ok";
    case ScanError::kEmpty:
      return "scan has no ranges";
    case ScanError::kNonFiniteHeader:
      return "angle or range limits are NaN/Inf";
    case ScanError::kZeroIncrement:
      return "angle_increment is zero";
    case ScanError::kInconsistentIncrement:
      return "angle_increment sign disagrees with angle_max - angle_min";
    case ScanError::kSizeMismatch:
      return "ranges.size() disagrees with (angle_max - angle_min) / angle_increment + 1";
    case ScanError::kNegativeRangeLimits:
      return "range_min or range_max is negative";
    case ScanError::kInvertedRangeLimits:
      return "range_min >= range_max";
    case ScanError::kAllNaN:
      return "every range is NaN";
    case ScanError::kTooFewBeams:
      return "fewer than 2 beams or a zero angular span (a planar scan needs at least 2)";
  }
  return "unknown scan error";
}

int expectedBeamCount(const LaserScan2D& s) {
  if (s.angle_increment == 0.0 || !std::isfinite(s.angle_increment)) return 0;
  return static_cast<int>(std::lround((s.angle_max - s.angle_min) / s.angle_increment)) + 1;
}

ScanError validateScan(const LaserScan2D& s) {
  if (s.ranges.empty()) return ScanError::kEmpty;
  if (!std::isfinite(s.angle_min) || !std::isfinite(s.angle_max) ||
      !std::isfinite(s.angle_increment) || !std::isfinite(s.range_min) ||
      !std::isfinite(s.range_max))
    return ScanError::kNonFiniteHeader;
  if (s.angle_increment == 0.0) return ScanError::kZeroIncrement;
  const double span = s.angle_max - s.angle_min;
  if (s.ranges.size() < 2 || span == 0.0) return ScanError::kTooFewBeams;
  if (span != 0.0 && (span > 0.0) != (s.angle_increment > 0.0))
    return ScanError::kInconsistentIncrement;
  if (s.range_min < 0.0 || s.range_max < 0.0) return ScanError::kNegativeRangeLimits;
  if (s.range_min >= s.range_max) return ScanError::kInvertedRangeLimits;
  // Drivers disagree on whether angle_max is the last beam or one past it: accept +-1.
  const int expected = expectedBeamCount(s);
  if (std::abs(static_cast<int>(s.ranges.size()) - expected) > 1) return ScanError::kSizeMismatch;
  if (std::all_of(s.ranges.begin(), s.ranges.end(), [](float r) { return std::isnan(r); }))
    return ScanError::kAllNaN;
  return ScanError::kOk;
}

std::vector<Point2> scanToPoints(const LaserScan2D& s, const Pose2& pose, double max_range,
                                 int decimation) {
  std::vector<Point2> out;
  decimation = std::max(1, decimation);
  out.reserve(s.ranges.size() / decimation + 1);
  const double rmax = std::min(s.range_max, max_range);
  const double c0 = std::cos(pose.yaw), s0 = std::sin(pose.yaw);
  for (size_t i = 0; i < s.ranges.size(); i += decimation) {
    const double r = s.ranges[i];
    if (!std::isfinite(r) || r < s.range_min || r > rmax) continue;
    const double a = s.angle_min + static_cast<double>(i) * s.angle_increment;
    const double lx = r * std::cos(a), ly = r * std::sin(a);
    out.push_back({pose.x + c0 * lx - s0 * ly, pose.y + s0 * lx + c0 * ly});
  }
  return out;
}

}  // namespace ispace_mapshare
