#include "ispace_mapshare/io/trajectory_io.h"

#include <cmath>
#include <iomanip>
#include <sstream>

#include "ispace_mapshare/io/yaml_util.h"

namespace ispace_mapshare {

using namespace yaml_util;

std::map<int, Pose2> loadGroundTruthSensors(const std::string& path,
                                            std::map<int, double>* clock_offsets) {
  const std::string text = readConfigFile(path);
  const YAML::Node root = load(text, path);
  const YAML::Node list = root.IsMap() ? root["sensors"] : YAML::Node();
  if (!list.IsDefined() || !list.IsSequence())
    throw ConfigError(path, "sensors", "must be a list of {id, pose}");
  std::map<int, Pose2> out;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string k = "sensors[" + std::to_string(i) + "]";
    const int id = getInt(list[i], "id", k + ".id", path, true, 0);
    out[id] = getPose(list[i]["pose"], k + ".pose", path);
    if (clock_offsets && list[i]["clock_offset"].IsDefined())
      (*clock_offsets)[id] = getDouble(list[i], "clock_offset", k + ".clock_offset", path, true, 0.0);
  }
  return out;
}

std::vector<TimedPose> loadTum(const std::string& path) {
  const std::string text = readConfigFile(path);
  std::vector<TimedPose> out;
  std::istringstream in(text);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    double t, x, y, z, qx, qy, qz, qw;
    if (!(ls >> t >> x >> y >> z >> qx >> qy >> qz >> qw))
      throw ConfigError(path, "line " + std::to_string(n),
                        "expected 't x y z qx qy qz qw', got '" + line + "'");
    out.push_back(
        {t, {x, y, std::atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))}});
  }
  return out;
}

std::string toTum(const std::vector<TimedPose>& traj) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(6);
  for (const auto& [t, p] : traj)
    o << t << " " << p.x << " " << p.y << " 0 0 0 " << std::sin(0.5 * p.yaw) << " "
      << std::cos(0.5 * p.yaw) << "\n";
  return o.str();
}

}  // namespace ispace_mapshare
