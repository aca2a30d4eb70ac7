/** \file
 * \brief Helpers shared by the nodes: validated parameters that name the key and the value.
 */
#pragma once

#include <ros/ros.h>

#include <stdexcept>
#include <string>

#include "ispace_mapshare/core/robot_detection.h"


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
/** \brief A robot footprint in move_base's forms: a list [[x, y], ...] or that list as a string.
 * Throws ParamError naming the parameter. */
RobotFootprint footprintParam(const ros::NodeHandle& nh, const std::string& key);
/** \brief A frame id parameter: non-empty, no leading '/', no whitespace (tf2). */
std::string frameParam(const ros::NodeHandle& nh, const std::string& key, const std::string& def);
/** \brief Checks a frame id from a message or a file; returns the reason it is bad or "". */
std::string badFrameReason(const std::string& frame);

}  // namespace ros_util
}  // namespace ispace_mapshare
