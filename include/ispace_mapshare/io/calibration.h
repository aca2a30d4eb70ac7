/** \file
 * \brief Sensors YAML (input) and calibration YAML (output), atomic file writes.
 *
 * Schemas (metres, degrees) are documented in the README (sections "Sensors YAML" and
 * "Calibration YAML").
 */
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/sensor.h"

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

/** \brief Parses the sensors YAML text. Throws ConfigError naming the key (e.g.
 * "sensors[1].initial_pose.yaw_deg") and the bad value. */
std::vector<SensorConfig> parseSensorsYaml(const std::string& text,
                                           const std::string& source = "<string>");
/** \brief Reads and parses a sensors YAML file (ConfigError if missing or malformed). */
std::vector<SensorConfig> loadSensorsYaml(const std::string& path);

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

}  // namespace ispace_mapshare
