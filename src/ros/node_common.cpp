#include "ispace_mapshare/ros/node_common.h"

#include "ispace_mapshare/ros/conversions.h"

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

bool lookupPose2(const tf2_ros::Buffer& tf, const std::string& target, const std::string& source,
                 const ros::Time& stamp, Pose2& out, std::string& err) {
  if (!tf.canTransform(target, source, stamp, ros::Duration(0.0), &err)) return false;
  try {
    const auto t = tf.lookupTransform(target, source, stamp);
    if (!ros_conv::fromTransformMsg(t.transform, out)) {
      err = "transform " + target + " <- " + source + " has a non-finite or denormalised rotation";
      return false;
    }
    return true;
  } catch (const tf2::TransformException& e) {
    err = e.what();
    return false;
  }
}

bool prepareRobotScan(const sensor_msgs::LaserScan& msg, const tf2_ros::Buffer& tf,
                      const std::string& fixed_frame, const std::string& base_frame,
                      LaserScan2D& scan, Pose2& base_in_fixed, Pose2& laser_on_base,
                      std::string& why) {
  scan = ros_conv::fromROS(msg);
  const ScanError e = validateScan(scan);
  if (e != ScanError::kOk) {
    why = std::string("invalid scan: ") + toString(e);
    return false;
  }
  return lookupPose2(tf, fixed_frame, base_frame, msg.header.stamp, base_in_fixed, why) &&
         lookupPose2(tf, base_frame, msg.header.frame_id, msg.header.stamp, laser_on_base, why);
}

}  // namespace ros_util
}  // namespace ispace_mapshare
