#include "ispace_mapshare/io/calibration.h"

#include "ispace_mapshare/io/yaml_util.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

namespace ispace_mapshare {

using namespace yaml_util;

std::vector<SensorConfig> parseSensorsYaml(const std::string& text, const std::string& src) {
  const YAML::Node root = load(text, src);
  if (!root.IsMap())
    throw ConfigError(src, "sensors", "the file must be a map with a 'sensors' list");
  checkKeys(root, {"sensors"}, "", src);
  return yaml_util::parseSensorList(root["sensors"], src);
}

std::vector<SensorConfig> yaml_util::parseSensorList(const YAML::Node& list,
                                                     const std::string& src,
                                                     const std::vector<std::string>& extra_keys) {
  std::vector<std::string> known{"id",           "frame",         "scan_topic",
                                 "initial_pose", "initial_sigma", "monitoring_range"};
  known.insert(known.end(), extra_keys.begin(), extra_keys.end());
  if (!list.IsDefined() || !list.IsSequence())
    throw ConfigError(src, "sensors", "value " + describe(list) + " must be a list of sensors");
  std::vector<SensorConfig> out;
  std::set<int> ids;
  std::set<std::string> frames;
  for (size_t i = 0; i < list.size(); ++i) {
    const YAML::Node s = list[i];
    const std::string k = "sensors[" + std::to_string(i) + "]";
    if (!s.IsMap()) throw ConfigError(src, k, "value " + describe(s) + " must be a map");
    checkKeys(s, known, k + ".", src);
    SensorConfig c;
    c.id = getInt(s, "id", k + ".id", src, true, 0);
    if (c.id < 0)
      throw ConfigError(src, k + ".id", "value '" + std::to_string(c.id) + "' must be >= 0");
    if (!ids.insert(c.id).second)
      throw ConfigError(src, k + ".id",
                        "value '" + std::to_string(c.id) + "' is used twice; ids must be unique");
    c.frame = getString(s, "frame", k + ".frame", src, false, "sensor_" + std::to_string(c.id));
    checkFrame(c.frame, k + ".frame", src);
    if (!frames.insert(c.frame).second)
      throw ConfigError(src, k + ".frame",
                        "value '" + c.frame + "' is used twice; frames must be unique");
    c.scan_topic = getString(s, "scan_topic", k + ".scan_topic", src, false, c.frame + "/scan");
    if (c.scan_topic.empty()) throw ConfigError(src, k + ".scan_topic", "is empty");
    const YAML::Node ip = s["initial_pose"];
    if (ip.IsDefined() && !ip.IsNull()) {
      if (!ip.IsMap())
        throw ConfigError(src, k + ".initial_pose",
                          "value " + describe(ip) + " must be {x, y, yaw_deg}");
      checkKeys(ip, {"x", "y", "yaw_deg"}, k + ".initial_pose.", src);
      c.has_initial_pose = true;
      c.initial_pose.x = getDouble(ip, "x", k + ".initial_pose.x", src, true, 0);
      c.initial_pose.y = getDouble(ip, "y", k + ".initial_pose.y", src, true, 0);
      c.initial_pose.yaw =
          wrapAngle(deg2rad(getYawDeg(ip, "yaw_deg", k + ".initial_pose.yaw_deg", src, true, 0)));
    }
    const YAML::Node is = s["initial_sigma"];
    if (is.IsDefined() && !is.IsNull()) {
      if (!is.IsMap())
        throw ConfigError(src, k + ".initial_sigma",
                          "value " + describe(is) + " must be {xy, yaw_deg}");
      checkKeys(is, {"xy", "yaw_deg"}, k + ".initial_sigma.", src);
      c.sigma_xy = getDouble(is, "xy", k + ".initial_sigma.xy", src, false, c.sigma_xy);
      c.sigma_yaw = deg2rad(
          getDouble(is, "yaw_deg", k + ".initial_sigma.yaw_deg", src, false, rad2deg(c.sigma_yaw)));
      if (!(c.sigma_xy > 0.0))
        throw ConfigError(src, k + ".initial_sigma.xy",
                          "value '" + std::to_string(c.sigma_xy) + "' must be > 0");
      if (!(c.sigma_yaw > 0.0))
        throw ConfigError(src, k + ".initial_sigma.yaw_deg",
                          "value '" + std::to_string(rad2deg(c.sigma_yaw)) + "' must be > 0");
    }
    c.monitoring_range = getDouble(s, "monitoring_range", k + ".monitoring_range", src, false, 0.0);
    if (c.monitoring_range < 0.0)
      throw ConfigError(
          src, k + ".monitoring_range",
          "value '" + std::to_string(c.monitoring_range) + "' must be > 0 (or omitted)");
    out.push_back(c);
  }
  return out;
}

std::string readFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    std::string why = std::strerror(errno);
    // A node started by roslaunch runs in ROS_HOME (~/.ros): a path relative to the shell's
    // directory is not found there. Say where it was looked for.
    char cwd[4096];
    if (!path.empty() && path[0] != '/' && ::getcwd(cwd, sizeof cwd))
      why += std::string(" (a relative path, looked for in the working directory '") + cwd +
             "'; give an absolute one)";
    throw std::runtime_error("cannot open '" + path + "': " + why);
  }
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::vector<SensorConfig> loadSensorsYaml(const std::string& path) {
  const std::string text = readConfigFile(path);
  return parseSensorsYaml(text, path);
}

std::string calibrationToYaml(const Calibration& c) {
  std::ostringstream o;
  o << std::setprecision(10);
  o << "# ispace_mapshare calibration: fixed sensor poses in the map frame.\n"
    << "# pose: metres and degrees; covariance: 3x3 row-major over x, y, yaw (m, rad).\n";
  o << "frame_id: " << c.frame_id << "\n";
  o << "sensors:" << (c.sensors.empty() ? " []\n" : "\n");
  for (const auto& e : c.sensors) {
    o << "  - id: " << e.id << "\n"
      << "    frame: " << e.frame << "\n"
      << "    pose: {x: " << e.pose.x << ", y: " << e.pose.y << ", yaw_deg: " << rad2deg(e.pose.yaw)
      << "}\n"
      << "    covariance: [";
    for (int k = 0; k < 9; ++k) o << (k ? ", " : "") << e.covariance(k / 3, k % 3);
    o << "]\n"
      << "    matched_cells: " << e.matched_cells << "\n"
      << "    slope_diff_deg: "
      << (std::isfinite(e.slope_diff_deg) ? std::to_string(e.slope_diff_deg) : std::string(".nan"))
      << "\n"
      << "    state: " << toString(e.state) << "\n";
    if (std::isfinite(e.clock_offset)) o << "    clock_offset_s: " << e.clock_offset << "\n";
  }
  return o.str();
}

Calibration parseCalibrationYaml(const std::string& text, const std::string& src) {
  const YAML::Node root = load(text, src);
  if (!root.IsMap())
    throw ConfigError(src, "frame_id", "the file must be a map with frame_id and sensors");
  Calibration c;
  c.frame_id = getString(root, "frame_id", "frame_id", src, true, "");
  checkFrame(c.frame_id, "frame_id", src);
  const YAML::Node list = root["sensors"];
  if (!list.IsDefined() || !list.IsSequence())
    throw ConfigError(src, "sensors", "value " + describe(list) + " must be a list");
  for (size_t i = 0; i < list.size(); ++i) {
    const YAML::Node s = list[i];
    const std::string k = "sensors[" + std::to_string(i) + "]";
    if (!s.IsMap()) throw ConfigError(src, k, "value " + describe(s) + " must be a map");
    checkKeys(s,
              {"id", "frame", "pose", "covariance", "matched_cells", "slope_diff_deg", "state",
               "clock_offset_s"},
              k + ".", src);
    CalibrationEntry e;
    e.id = getInt(s, "id", k + ".id", src, true, 0);
    e.frame = getString(s, "frame", k + ".frame", src, true, "");
    checkFrame(e.frame, k + ".frame", src);
    const YAML::Node p = s["pose"];
    if (!p.IsDefined() || !p.IsMap())
      throw ConfigError(src, k + ".pose", "value " + describe(p) + " must be {x, y, yaw_deg}");
    e.pose.x = getDouble(p, "x", k + ".pose.x", src, true, 0);
    e.pose.y = getDouble(p, "y", k + ".pose.y", src, true, 0);
    e.pose.yaw = wrapAngle(deg2rad(getDouble(p, "yaw_deg", k + ".pose.yaw_deg", src, true, 0)));
    const YAML::Node cov = s["covariance"];
    if (cov.IsDefined()) {
      if (!cov.IsSequence() || cov.size() != 9)
        throw ConfigError(src, k + ".covariance",
                          "value " + describe(cov) + " must be a list of 9 numbers");
      for (int j = 0; j < 9; ++j) {
        try {
          e.covariance(j / 3, j % 3) = cov[j].as<double>();
        } catch (const YAML::Exception&) {
          throw ConfigError(src, k + ".covariance[" + std::to_string(j) + "]",
                            "value " + describe(cov[j]) + " is not a number");
        }
      }
    }
    e.matched_cells = getInt(s, "matched_cells", k + ".matched_cells", src, false, 0);
    const YAML::Node sd = s["slope_diff_deg"];
    e.slope_diff_deg = std::numeric_limits<double>::quiet_NaN();
    if (sd.IsDefined() && !sd.IsNull()) {
      try {
        e.slope_diff_deg = sd.as<double>();
      } catch (const YAML::Exception&) {
        throw ConfigError(src, k + ".slope_diff_deg", "value " + describe(sd) + " is not a number");
      }
    }
    const std::string st = getString(s, "state", k + ".state", src, false, "unseen");
    if (!parseSensorState(st, e.state))
      throw ConfigError(src, k + ".state",
                        "value '" + st + "' must be unseen, tracking or converged");
    if (s["clock_offset_s"].IsDefined())
      e.clock_offset = getDouble(s, "clock_offset_s", k + ".clock_offset_s", src, true, 0.0);
    c.sensors.push_back(e);
  }
  return c;
}

Calibration loadCalibrationYaml(const std::string& path) {
  const std::string text = readConfigFile(path);
  return parseCalibrationYaml(text, path);
}

std::string calibrationToLaunch(const Calibration& c) {
  std::ostringstream o;
  o << std::setprecision(10);
  o << "<?xml version=\"1.0\"?>\n<!-- Generated by ispace_mapshare: the calibrated fixed sensors "
       "as static transforms.\n"
       "     args: x y z qx qy qz qw parent_frame child_frame -->\n<launch>\n";
  for (const auto& e : c.sensors) {
    if (e.state == SensorState::kUnseen) {
      o << "  <!-- sensor " << e.id << " (" << e.frame
        << ") was never visited: not calibrated -->\n";
      continue;
    }
    o << "  <node pkg=\"tf2_ros\" type=\"static_transform_publisher\" name=\"" << e.frame
      << "_tf\" args=\"" << e.pose.x << " " << e.pose.y << " 0 0 0 " << std::sin(0.5 * e.pose.yaw)
      << " " << std::cos(0.5 * e.pose.yaw) << " " << c.frame_id << " " << e.frame << "\"/>\n";
  }
  o << "</launch>\n";
  return o.str();
}

std::string calibrationToUrdf(const Calibration& c, const std::string& name) {
  std::ostringstream o;
  o << std::setprecision(10);
  o << "<?xml version=\"1.0\"?>\n<!-- Generated by ispace_mapshare: calibrated fixed sensors. "
       "-->\n<robot name=\""
    << name << "\">\n  <link name=\"" << c.frame_id << "\"/>\n";
  for (const auto& e : c.sensors) {
    if (e.state == SensorState::kUnseen) continue;
    o << "  <link name=\"" << e.frame << "\"/>\n  <joint name=\"" << c.frame_id << "_to_" << e.frame
      << "\" type=\"fixed\">\n    <parent link=\"" << c.frame_id << "\"/>\n    <child link=\""
      << e.frame << "\"/>\n    <origin xyz=\"" << e.pose.x << " " << e.pose.y << " 0\" rpy=\"0 0 "
      << e.pose.yaw << "\"/>\n  </joint>\n";
  }
  o << "</robot>\n";
  return o.str();
}

void saveCalibrationYaml(const std::string& path, const Calibration& c) {
  writeFileAtomic(path, calibrationToYaml(c));
}

void writeFileAtomic(const std::string& path, const std::string& content) {
  const std::string tmpl = path + ".tmp.XXXXXX";
  std::vector<char> name(tmpl.begin(), tmpl.end());
  name.push_back('\0');
  const int fd = ::mkstemp(name.data());
  if (fd < 0)
    throw std::runtime_error("cannot create a temporary file next to '" + path +
                             "': " + std::strerror(errno));
  const std::string tmp(name.data());
  auto fail = [&](const std::string& what) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    throw std::runtime_error(what + " '" + tmp + "': " + std::strerror(err));
  };
  size_t off = 0;
  while (off < content.size()) {
    const ssize_t n = ::write(fd, content.data() + off, content.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail("cannot write");
    }
    off += static_cast<size_t>(n);
  }
  ::fchmod(fd, 0644);
  if (::fsync(fd) != 0) fail("cannot flush");
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot close '" + tmp + "': " + std::strerror(err));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot rename '" + tmp + "' to '" + path +
                             "': " + std::strerror(err));
  }
}

}  // namespace ispace_mapshare
