#include "ispace_mapshare/ros/local_map_node.h"

#include <fstream>

#include "ispace_mapshare/io/map_io.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/node_common.h"
#include "ispace_mapshare/ros/robot_step.h"

namespace ispace_mapshare {

using namespace ros_util;

LocalMapNode::LocalMapNode(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

LocalMapNode::~LocalMapNode() {
  if (builder_ && !map_file_.empty() && builder_->scanCount() > 0) {
    try {
      saveLocalMapCounts(*builder_, map_file_);
    } catch (const std::exception& e) {
      ROS_ERROR("local_map_node: cannot save the local map to '%s': %s", map_file_.c_str(),
                e.what());
    }
  }
}

bool LocalMapNode::init() {
  LocalMapBuilderParams p;
  double publish_period, save_period;
  try {
    frame_ = param<std::string>(pnh_, "frame", "");
    if (!frame_.empty() && !badFrameReason(frame_).empty())
      throw ParamError("parameter '" + pnh_.resolveName("frame") + "' = '" + frame_ + "' " +
                       badFrameReason(frame_));
    p.resolution = positiveParam(pnh_, "resolution", p.resolution);
    p.max_range = positiveParam(pnh_, "max_range", p.max_range);
    p.features.static_probability =
        positiveParam(pnh_, "static_probability", p.features.static_probability);
    if (p.features.static_probability >= 1.0)
      throw ParamError("parameter '" + pnh_.resolveName("static_probability") +
                       "' must be in (0, 1)");
    publish_period = positiveParam(pnh_, "publish_period", 2.0);
    save_period = positiveParam(pnh_, "save_period", 30.0);
    map_file_ = param<std::string>(pnh_, "map_file", "");
  } catch (const ParamError& e) {
    ROS_FATAL("local_map_node: %s", e.what());
    return false;
  }
  builder_ = std::make_unique<LocalMapBuilder>(p);
  if (!map_file_.empty() && std::ifstream(map_file_).good()) {
    try {
      loadLocalMapCounts(*builder_, map_file_);
      ROS_INFO("local_map_node: loaded %zu scans of local map from '%s'", builder_->scanCount(),
               map_file_.c_str());
    } catch (const std::exception& e) {
      // Never overwrite a file this unit cannot read back: it may be someone else's file, or a
      // map of another grid that would be lost.
      ROS_FATAL("local_map_node: parameter '%s': %s; refusing to overwrite it (move it away or "
                "choose another map_file)",
                pnh_.resolveName("map_file").c_str(), e.what());
      return false;
    }
  }
  map_pub_ = nh_.advertise<nav_msgs::OccupancyGrid>("local_map", 1, true);
  data_pub_ = nh_.advertise<ispace_mapshare::LocalMapData>("local_map_data", 1, true);
  scan_sub_ = nh_.subscribe("scan", 10, &LocalMapNode::onScan, this);
  publish_timer_ = nh_.createTimer(ros::Duration(publish_period), &LocalMapNode::publish, this);
  if (!map_file_.empty())
    save_timer_ = nh_.createTimer(ros::Duration(save_period), &LocalMapNode::save, this);
  watchdog_ = nh_.createTimer(ros::Duration(5.0), [this](const ros::TimerEvent&) {
    if (last_scan_.isZero() || (ros::Time::now() - last_scan_).toSec() > 5.0)
      ROS_WARN_THROTTLE(30.0, "local_map_node: no scan on '%s' for 5 s",
                        scan_sub_.getTopic().c_str());
  });
  ROS_INFO(
      "local_map_node: scan '%s', %.3f m cells, %.1f m range, local map on '%s' every %.1f s%s%s",
      scan_sub_.getTopic().c_str(), p.resolution, p.max_range, map_pub_.getTopic().c_str(),
      publish_period, map_file_.empty() ? "" : ", saved to ", map_file_.c_str());
  return true;
}

void LocalMapNode::onScan(const sensor_msgs::LaserScan::ConstPtr& msg) {
  last_scan_ = ros::Time::now();
  const std::string frame = stripLeadingSlash(msg->header.frame_id);
  if (frame_.empty()) frame_ = frame;
  if (frame != frame_) {
    ROS_WARN_THROTTLE(10.0,
                      "local_map_node: scan in frame '%s' but this unit's frame is '%s'; dropped",
                      frame.c_str(), frame_.c_str());
    ++dropped_;
    return;
  }
  const ScanError e = builder_->insertScan(ros_conv::fromROS(*msg));
  if (e != ScanError::kOk) {
    ++dropped_;
    ROS_WARN_THROTTLE(10.0, "local_map_node: dropping scan: %s (%zu dropped so far)", toString(e),
                      dropped_);
  }
}

void LocalMapNode::publish(const ros::TimerEvent&) {
  if (builder_->scanCount() == 0 || frame_.empty()) return;
  const auto map = builder_->build();
  const ros::Time now = ros::Time::now();
  map_pub_.publish(ros_conv::toOccupancyGrid(*map, frame_, now));
  data_pub_.publish(ros_conv::toLocalMapMsg(*map, frame_, now, builder_->scanCount()));
}

void LocalMapNode::save(const ros::TimerEvent&) {
  if (builder_->scanCount() == 0) return;
  try {
    saveLocalMapCounts(*builder_, map_file_);
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(60.0, "local_map_node: cannot save the local map to '%s': %s",
                       map_file_.c_str(), e.what());
  }
}

}  // namespace ispace_mapshare
