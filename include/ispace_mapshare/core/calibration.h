/** \file
 * \brief Sensors YAML (input) and calibration YAML (output), atomic file writes.
 *
 * Schemas (metres, degrees) are documented in config/sensors_paper.yaml and the README.
 */
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/sensor_pose_filter.h"

namespace ispace_mapshare {

/** \brief A configuration error that names the offending key and value. */
class ConfigError : public std::runtime_error {
 public:
  ConfigError(const std::string& source, const std::string& key, const std::string& what)
      : std::runtime_error(source + ": " + key + ": " + what), key_(key) {}
  const std::string& key() const { return key_; }

 private:
  std::string key_;
};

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

/** \brief Parses the sensors YAML text. Throws ConfigError naming the key (e.g.
 * "sensors[1].initial_pose.yaw_deg") and the bad value. */
std::vector<SensorConfig> parseSensorsYaml(const std::string& text,
                                           const std::string& source = "<string>");
/** \brief Reads and parses a sensors YAML file (ConfigError if missing or malformed). */
std::vector<SensorConfig> loadSensorsYaml(const std::string& path);

/** \brief One calibrated sensor. */
struct CalibrationEntry {
  int id = 0;
  std::string frame;
  Pose2 pose;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  ///< x, y, yaw in m and rad
  int matched_cells = 0;
  double slope_diff_deg = 0.0;  ///< NaN if never measured
  SensorState state = SensorState::kUnseen;
};

struct Calibration {
  std::string frame_id = "map";
  std::vector<CalibrationEntry> sensors;
};

std::string calibrationToYaml(const Calibration& c);
Calibration parseCalibrationYaml(const std::string& text, const std::string& source = "<string>");
Calibration loadCalibrationYaml(const std::string& path);
/** \brief Writes the calibration YAML atomically. */
void saveCalibrationYaml(const std::string& path, const Calibration& c);

/** \brief A roslaunch file with one tf2_ros static_transform_publisher per calibrated sensor
 * (args "x y z qx qy qz qw parent child": explicit quaternion, parent and child). */
std::string calibrationToLaunch(const Calibration& c);
/** \brief A URDF snippet: one fixed joint per sensor from the calibration's frame_id. */
std::string calibrationToUrdf(const Calibration& c,
                              const std::string& robot_name = "intelligent_space");

/** \brief Writes \a content to \a path atomically: a temporary file in the same directory is
 * written, flushed to disk and renamed over \a path, so a crash never leaves a partial file and
 * the previous version survives any failure. Throws std::runtime_error with errno text. */
void writeFileAtomic(const std::string& path, const std::string& content);

/** \brief Reads a whole file; throws std::runtime_error naming the path. */
std::string readFile(const std::string& path);

/** \brief Parses a state name ("unseen", "tracking", "converged"). */
bool parseSensorState(const std::string& s, SensorState& out);

}  // namespace ispace_mapshare
