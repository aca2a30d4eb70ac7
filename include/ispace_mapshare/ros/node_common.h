/** \file
 * \brief Helpers shared by the nodes: validated parameters that name the key, TF lookups that
 * never block, throttled warnings.
 */
#pragma once

#include <ros/ros.h>
#include <tf2_ros/buffer.h>

#include <stdexcept>
#include <string>

#include <sensor_msgs/LaserScan.h>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/laser_scan.h"

namespace ispace_mapshare {
namespace ros_util {

/** \brief A bad parameter: the message names the key, the value and what is allowed. */
class ParamError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/** \brief Reads ~key with a default; throws ParamError when it exists with the wrong type. */
template <typename T>
T param(const ros::NodeHandle& nh, const std::string& key, const T& def) {
  if (!nh.hasParam(key)) return def;
  T v;
  if (!nh.getParam(key, v))
    throw ParamError("parameter '" + nh.resolveName(key) + "' has the wrong type");
  return v;
}

double positiveParam(const ros::NodeHandle& nh, const std::string& key, double def);
/** \brief A frame id parameter: non-empty, no leading '/', no whitespace (tf2). */
std::string frameParam(const ros::NodeHandle& nh, const std::string& key, const std::string& def);
/** \brief Checks a frame id from a message or a file; returns the reason it is bad or "". */
std::string badFrameReason(const std::string& frame);

/** \brief target <- source at \a stamp without waiting; false (and \a err) when unavailable. */
bool lookupPose2(const tf2_ros::Buffer& tf, const std::string& target, const std::string& source,
                 const ros::Time& stamp, Pose2& out, std::string& err);

/** \brief A robot scan made ready for the core: converted and validated, with base_link in
 * \a fixed_frame and the laser on base_link at the scan's stamp (no waiting). Returns false with
 * the reason (invalid scan or missing transform) in \a why. */
bool prepareRobotScan(const sensor_msgs::LaserScan& msg, const tf2_ros::Buffer& tf,
                      const std::string& fixed_frame, const std::string& base_frame,
                      LaserScan2D& scan, Pose2& base_in_fixed, Pose2& laser_on_base,
                      std::string& why);

}  // namespace ros_util
}  // namespace ispace_mapshare
