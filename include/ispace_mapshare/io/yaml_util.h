/** \file
 * \brief Helpers for reading YAML with errors that name the key and the value (io and sim).
 */
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

#include "ispace_mapshare/io/calibration.h"

namespace ispace_mapshare {
namespace yaml_util {

std::string describe(const YAML::Node& n);
YAML::Node load(const std::string& text, const std::string& src);
double getDouble(const YAML::Node& parent, const std::string& name, const std::string& key,
                 const std::string& src, bool required, double def);
int getInt(const YAML::Node& parent, const std::string& name, const std::string& key,
           const std::string& src, bool required, int def);
bool getBool(const YAML::Node& parent, const std::string& name, const std::string& key,
             const std::string& src, bool def);
std::string getString(const YAML::Node& parent, const std::string& name, const std::string& key,
                      const std::string& src, bool required, const std::string& def);
/** Every key of the map \a n must be one of \a known: an unknown one is a ConfigError naming it
 * (prefix + key) and the closest known key ("initial_pos" is not silently "no guess"). */
void checkKeys(const YAML::Node& n, const std::vector<std::string>& known,
               const std::string& prefix, const std::string& src);
/** A yaw in degrees: outside [-360, 360] is an error; a value that looks like radians (a
 * multiple of 15 degrees written in radians, e.g. -1.5708) gets a warning on stderr. */
double getYawDeg(const YAML::Node& parent, const std::string& name, const std::string& key,
                 const std::string& src, bool required, double def);
/** A list of \a n numbers, e.g. [x, y]. */
std::vector<double> getNumbers(const YAML::Node& n, size_t count, const std::string& key,
                               const std::string& src);
/** {x, y, yaw_deg} -> Pose2 (yaw in rad). */
Pose2 getPose(const YAML::Node& n, const std::string& key, const std::string& src);
/** A number that must be > 0. */
double getPositive(const YAML::Node& parent, const std::string& name, const std::string& key,
                   const std::string& src, double def);
/** The sensors list of a sensors YAML (also embedded in scenario files, whose entries may carry
 * \a extra_keys). */
std::vector<SensorConfig> parseSensorList(const YAML::Node& list, const std::string& src,
                                          const std::vector<std::string>& extra_keys = {});
/** Reads a whole configuration file; a missing or unreadable file is a ConfigError on "(file)". */
std::string readConfigFile(const std::string& path);
void checkFrame(const std::string& frame, const std::string& key, const std::string& src);

}  // namespace yaml_util
}  // namespace ispace_mapshare
