/** \file
 * \brief sensor_pose_node (the companion): one particle filter per fixed sensor (core
 * MapSharing). Decides when the robot is in a sensor's monitoring area, runs the paper's
 * Fig. 5(1) + 5(3) comparisons every `comparison_distance` of robot travel, publishes the
 * estimates (for the SLAM node's plugin term, rviz and users) and broadcasts map -> sensor
 * frames: on /tf while tracking, on /tf_static (all converged sensors in one message) once
 * converged. Saves the calibration (YAML + launch + URDF) on request.
 */
#pragma once

#include <message_filters/subscriber.h>
#include <nav_msgs/OccupancyGrid.h>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/message_filter.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <memory>
#include <string>
#include <vector>

#include "ispace_mapshare/ResetSensor.h"
#include "ispace_mapshare/core/map_sharing.h"

namespace ispace_mapshare {

class SensorPoseNode {
 public:
  SensorPoseNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  bool init();
  /** \brief Writes calibration.yaml, sensors_static_tf.launch and sensors.urdf to \a dir. */
  bool saveCalibration(const std::string& dir, std::string& message);

 private:
  void onRobotScan(const sensor_msgs::LaserScan::ConstPtr& msg);
  void onSensorScan(size_t i, const sensor_msgs::LaserScan::ConstPtr& msg);
  void onLocalMap(size_t i, const nav_msgs::OccupancyGrid::ConstPtr& msg);
  void publishState(const ros::TimerEvent&);
  void publishTf(const ros::TimerEvent&);
  bool onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool onReset(ResetSensor::Request& req, ResetSensor::Response& res);

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<tf2_ros::Buffer> tf_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  tf2_ros::TransformBroadcaster tf_pub_;
  tf2_ros::StaticTransformBroadcaster tf_static_pub_;
  std::unique_ptr<message_filters::Subscriber<sensor_msgs::LaserScan>> scan_sub_;
  std::unique_ptr<tf2_ros::MessageFilter<sensor_msgs::LaserScan>> scan_filter_;
  std::vector<ros::Subscriber> sensor_subs_;
  std::vector<ros::Publisher> local_map_pubs_;
  std::vector<size_t> local_map_published_;
  ros::Publisher sensors_pub_, particles_pub_, markers_pub_;
  ros::ServiceServer save_srv_, reset_srv_;
  ros::Timer state_timer_, tf_timer_;
  std::vector<SensorConfig> sensors_;
  std::unique_ptr<MapSharing> sharing_;
  std::string map_frame_, base_frame_, output_dir_, local_maps_source_;
  double robot_max_range_ = 5.0;
  std::vector<bool> static_sent_;
  std::vector<Pose2> static_pose_;
  std::vector<ros::Time> last_sensor_scan_;
  std::vector<Point2> last_scan_world_;
};

}  // namespace ispace_mapshare
