/** \file
 * \brief What describes one fixed sensor, one type per role: SensorConfig (what the user
 * configured: the input) and CalibrationEntry (what was estimated: the output, as saved).
 *
 * The other types that mention a sensor each serve one stage and are built from these:
 * SensorPoseEstimate (sensor_pose_filter.h) is one filter's state, SensorStatus (map_sharing.h)
 * the pipeline's record of a sensor (config, estimate, comparisons), SharedSensor
 * (distributed_sensor_term.h) what the robot's particle filter needs of it (pose, confidence,
 * local map; SensorEstimate.msg carries it between the nodes), FixedSensorConfig (sim/scenario.h)
 * a simulated sensor: a SensorConfig plus its true pose and laser.
 */
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief Where a sensor's estimate stands (numbering as in SensorEstimate.msg). After the joint
 * refinement: kUnobservable, a direction its view does not constrain (two parallel walls only),
 * the pose along it is not to be trusted; kInconsistent, the robot's scans fall in space the
 * sensor saw as free (a wrong mode of its filter): the pose is not to be trusted at all;
 * kAmbiguous, the global search found two places that fit its view about equally. */
enum class SensorState : uint8_t {
  kUnseen = 0,
  kTracking = 1,
  kConverged = 2,
  kUnobservable = 3,
  kInconsistent = 4,
  kAmbiguous = 5  ///< two places in the map fit the sensor's view about equally (global search)
};
const char* toString(SensorState s);
/** \brief Parses a state name ("unseen", "tracking", "converged"). */
bool parseSensorState(const std::string& s, SensorState& out);

/** \brief One fixed sensor as configured by the user. */
struct SensorConfig {
  int id = 0;
  std::string frame;       ///< tf frame, no leading '/'
  std::string scan_topic;  ///< its LaserScan topic
  bool has_initial_pose = false;
  Pose2 initial_pose;                ///< map frame (yaw in rad)
  double sigma_xy = 0.5;             ///< initial uncertainty (m)
  double sigma_yaw = deg2rad(10.0);  ///< (rad)
  double monitoring_range = 0.0;     ///< m; 0 = the scan's range_max
};

/** \brief One calibrated sensor. */
struct CalibrationEntry {
  int id = 0;
  std::string frame;
  Pose2 pose;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  ///< x, y, yaw in m and rad
  int matched_cells = 0;
  double slope_diff_deg = 0.0;  ///< NaN if never measured
  SensorState state = SensorState::kUnseen;
  /** The sensor's clock minus the robot's (s), estimated from its detections of the robot;
   * NaN when not estimated. */
  double clock_offset = std::numeric_limits<double>::quiet_NaN();
};

struct Calibration {
  std::string frame_id = "map";
  std::vector<CalibrationEntry> sensors;
};

}  // namespace ispace_mapshare
