/** \file
 * \brief local_map_node: runs on a fixed sensor unit. Builds the sensor's static local map from
 * its own scans (core LocalMapBuilder) and publishes it latched in the sensor's frame, as
 * nav_msgs/OccupancyGrid (`local_map`, for rviz and map tools) and as ispace_mapshare/LocalMap
 * (`local_map_data`, with hit counts and centroids: what the companion compares with); saves it
 * to disk periodically and loads it at start-up (never overwriting a file it cannot read).
 */
#pragma once

#include <nav_msgs/OccupancyGrid.h>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>

#include <memory>
#include <string>

#include "ispace_mapshare/core/local_map_builder.h"

namespace ispace_mapshare {

class LocalMapNode {
 public:
  LocalMapNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  /** \brief Reads and validates parameters, loads a saved map; false on a fatal error (logged). */
  bool init();
  ~LocalMapNode();

 private:
  void onScan(const sensor_msgs::LaserScan::ConstPtr& msg);
  void publish(const ros::TimerEvent&);
  void save(const ros::TimerEvent&);

  ros::NodeHandle nh_, pnh_;
  ros::Subscriber scan_sub_;
  ros::Publisher map_pub_, data_pub_;
  ros::Timer publish_timer_, save_timer_, watchdog_;
  std::unique_ptr<LocalMapBuilder> builder_;
  std::string frame_, map_file_;
  ros::Time last_scan_;
  size_t dropped_ = 0;
};

}  // namespace ispace_mapshare
