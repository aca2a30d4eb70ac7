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

RobotFootprint footprintParam(const ros::NodeHandle& nh, const std::string& key) {
  const std::string name = nh.resolveName(key);
  XmlRpc::XmlRpcValue v;
  if (!nh.getParam(key, v)) throw ParamError("parameter '" + name + "' could not be read");
  try {
    if (v.getType() == XmlRpc::XmlRpcValue::TypeString)
      return parseFootprintString(static_cast<std::string>(v));
    if (v.getType() != XmlRpc::XmlRpcValue::TypeArray)
      throw std::invalid_argument("must be a list [[x, y], ...] or that list as a string");
    const auto number = [](XmlRpc::XmlRpcValue& x) {
      if (x.getType() == XmlRpc::XmlRpcValue::TypeInt) return static_cast<double>(static_cast<int>(x));
      if (x.getType() == XmlRpc::XmlRpcValue::TypeDouble) return static_cast<double>(x);
      throw std::invalid_argument("a coordinate is not a number");
    };
    std::vector<Point2> pts;
    for (int i = 0; i < v.size(); ++i) {
      if (v[i].getType() != XmlRpc::XmlRpcValue::TypeArray || v[i].size() != 2)
        throw std::invalid_argument("point " + std::to_string(i) + " is not [x, y]");
      pts.push_back({number(v[i][0]), number(v[i][1])});
    }
    return RobotFootprint(pts);
  } catch (const std::invalid_argument& e) {
    throw ParamError("parameter '" + name + "': " + e.what());
  }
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
