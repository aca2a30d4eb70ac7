/** \file
 * \brief CARMEN log files (the Radish / Freiburg 2D-SLAM datasets): FLASER, ROBOTLASER1, ODOM
 * and PARAM lines, plain or gzip. Other message types (NEFF, SYNC, TRUEPOS, RLASER, ...) are
 * skipped; a malformed line of a known type is a ConfigError naming the file and the line.
 */
#pragma once

#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief One laser reading of the front laser. */
struct CarmenScan {
  double stamp = 0.0;      ///< ipc timestamp (s)
  double angle_min = 0.0;  ///< rad, in the laser frame
  double angle_increment = 0.0;
  double max_range = 0.0;         ///< readings at or beyond it are "no return" (0: unknown)
  std::vector<float> ranges;      ///< m
  Pose2 laser_pose;               ///< in the log's world frame (corrected logs: the corrected pose)
  Pose2 robot_pose;               ///< odometry of the robot (base) at the reading
  bool has_laser_offset = false;  ///< ROBOTLASER1: laser_pose is the robot pose + the mount
  size_t odometry_before = 0;     ///< ODOM lines before this one in the file
};

struct CarmenOdom {
  double stamp = 0.0;
  Pose2 pose;
};

struct CarmenLog {
  std::vector<CarmenScan> scans;
  std::vector<CarmenOdom> odometry;
  double frontlaser_offset = 0.0;  ///< PARAM robot_frontlaser_offset (m, along x)
  double fov = 0.0;                ///< PARAM laser_front_laser_fov (rad) or 0 when absent
  double resolution = 0.0;         ///< PARAM laser_front_laser_resolution (rad) or 0
  size_t skipped_lines = 0;        ///< lines of other message types
  /** Whether every scan's odometry equals its laser pose (a corrected log has this; so has a raw
   * log with a zero laser offset: the file alone cannot tell them apart). */
  bool odometryEqualsLaserPose() const;
};

/** \brief The robot's own odometry at each scan of a corrected log, when the log keeps it:
 * GMapping's corrected logs (those of the SLAM benchmarks) write after each scan an ODOM line
 * stamped 0 holding the scan's corrected pose, and then the wheel odometry re-anchored there, so
 * the raw odometry is the chain of the ODOM lines' increments, restarted at each anchor. The
 * pose at a scan is that of the last stamped ODOM line before it, in the chain's frame (the first
 * one's). \a measured (when given) gets, per scan k, whether the step from scan k - 1 is the
 * log's: scan k has an ODOM line within 0.1 s before it, and so has scan k - 1 or an anchor
 * follows it (some logs drop the odometry for seconds: such a step reads as no motion; [0] is
 * true). Empty, with the reason in \a why, when the log has not that form: fewer than 90 % of the
 * scans followed by an anchor or with such an ODOM line. */
std::vector<Pose2> recoverLogOdometry(const CarmenLog& log, std::vector<bool>* measured = nullptr,
                                      std::string* why = nullptr);

/** \brief Reads a CARMEN log (gzip when the file starts with the gzip magic). FLASER angles:
 * the PARAMs' field of view (default 180 deg) from -fov/2, fov/(n-1) apart for an odd count of
 * readings (181, 361) and fov/n for an even one (180, 360: 1 and 0.5 deg). */
CarmenLog readCarmenLog(const std::string& path);
/** \brief The same from text already in memory (\a name for the error messages). */
CarmenLog parseCarmenLog(const std::string& text, const std::string& name);

}  // namespace ispace_mapshare
