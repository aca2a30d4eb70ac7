/** \file
 * \brief mapshare_slam_node: MRPT's RBPF grid mapper (core SlamEngine) with the plugin's
 * distributed-sensor term. Scans come through a tf2 MessageFilter, odometry from TF
 * odom -> base_link; it owns map -> odom and publishes the map like map_server expects.
 */
#pragma once

#include <message_filters/subscriber.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Path.h>
#include <diagnostic_updater/diagnostic_updater.h>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/message_filter.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "ispace_mapshare/LocalMapData.h"
#include "ispace_mapshare/PosesAt.h"
#include "ispace_mapshare/SensorEstimateArray.h"
#include "ispace_mapshare/core/distributed_sensor_term.h"
#include "ispace_mapshare/slam/slam_engine.h"

namespace ispace_mapshare {

class SlamNode {
 public:
  SlamNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  /** \brief Saves the map (map_file_prefix) when save_on_shutdown is set. */
  ~SlamNode();
  /** \brief setParams() then setRosInterfaces(); false on a fatal error (logged). */
  bool init();

 private:
  bool setParams();
  void setRosInterfaces();
  void onScan(const sensor_msgs::LaserScan::ConstPtr& msg);
  void onSensors(const SensorEstimateArray::ConstPtr& msg);
  void onLocalMap(int id, const LocalMapData::ConstPtr& msg);
  /** The companion's term inputs of every sensor (SensorEstimate.term_*), with its local map. */
  std::vector<SharedSensor> termSensors() const;
  /** ~trajectory: the best particle's pose at every RBPF step (latched, with the map). On each
   * one the companion asks ~poses_at for the stamps it holds and re-evaluates the sensors. */
  void publishTrajectory();
  /** ~poses_at: the best particle's pose at processed scans' stamps (SlamEngine::posesAt). */
  bool onPosesAt(PosesAt::Request& req, PosesAt::Response& res);
  void publishMap(const ros::TimerEvent&);
  void publishTf(const ros::TimerEvent&);
  bool onSaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  /** /diagnostics: scans used and dropped (by reason), RBPF steps, time since the last scan. */
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& st);

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<tf2_ros::Buffer> tf_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  tf2_ros::TransformBroadcaster tf_pub_;
  ros::Time last_tf_;  ///< the stamp of the last map -> odom sent
  std::unique_ptr<message_filters::Subscriber<sensor_msgs::LaserScan>> scan_sub_;
  std::unique_ptr<tf2_ros::MessageFilter<sensor_msgs::LaserScan>> scan_filter_;
  ros::Subscriber sensors_sub_;
  std::vector<ros::Subscriber> local_map_subs_;
  ros::Publisher map_pub_, meta_pub_, pose_pub_, cloud_pub_, path_pub_, trajectory_pub_;
  ros::ServiceServer save_srv_, poses_srv_;
  ros::Timer map_timer_, tf_timer_, watchdog_;
  ros::WallTimer diag_timer_;
  std::unique_ptr<diagnostic_updater::Updater> diag_;
  std::map<std::string, size_t> drops_;  ///< robot scans dropped, by reason (diagnostics)
  size_t used_ = 0;
  std::unique_ptr<SlamEngine> slam_;
  std::string map_frame_, odom_frame_, base_frame_, map_prefix_, companion_;
  double map_period_ = 2.0, tf_period_ = 0.05;
  bool save_on_shutdown_ = true;
  double max_range_ = 5.0, tf_delay_ = 0.1;
  mutable std::mutex mutex_;
  Pose2 map_to_odom_;
  bool have_pose_ = false;
  ros::Time last_scan_, last_stamp_;
  struct Shared {
    SharedSensor term;  ///< confidence 0 until the companion says otherwise
    LocalMap::ConstPtr map;
  };
  std::map<int, Shared> shared_;
  nav_msgs::Path path_;
};

}  // namespace ispace_mapshare
