#include "ispace_mapshare/ros/node_common.h"

#include <cmath>

namespace ispace_mapshare {
namespace ros_util {

double positiveParam(const ros::NodeHandle& nh, const std::string& key, double def) {
  const double v = param<double>(nh, key, def);
  if (!(v > 0.0) || !std::isfinite(v))
    throw ParamError("parameter '" + nh.resolveName(key) + "' = " + std::to_string(v) +
                     ": must be a finite number > 0");
  return v;
}

std::string badFrameReason(const std::string& f) {
  if (f.empty()) return "is empty";
  if (f[0] == '/') return "starts with '/' (tf2 frame ids have no leading slash)";
  if (f.find_first_of(" \t\n") != std::string::npos) return "contains whitespace";
  return "";
}

std::string frameParam(const ros::NodeHandle& nh, const std::string& key, const std::string& def) {
  const std::string f = param<std::string>(nh, key, def);
  const std::string why = badFrameReason(f);
  if (!why.empty())
    throw ParamError("parameter '" + nh.resolveName(key) + "' = '" + f + "' " + why);
  return f;
}

}  // namespace ros_util
}  // namespace ispace_mapshare
