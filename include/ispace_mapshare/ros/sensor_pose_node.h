/** \file
 * \brief sensor_pose_node (the companion): one particle filter per fixed sensor (core
 * MapSharing). Pairs each robot scan with the SLAM node's pose of that very scan (or, with
 * robot_pose_topic "", with TF map -> base_link), runs the paper's Fig. 5(1) + 5(3) comparisons
 * that are due (the robot step shared with the replay), and publishes at once what the SLAM
 * node's plugin term needs (~sensors with the term inputs, ~local_map_data_<id>). Re-evaluates
 * the sensors on every trajectory the SLAM node publishes, so its estimates hold in that map.
 * Broadcasts map -> sensor frames (on /tf while tracking, on /tf_static once converged) and saves
 * the calibration (YAML + launch + URDF) on request and at shutdown.
 */
#pragma once

#include <diagnostic_updater/diagnostic_updater.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <message_filters/subscriber.h>
#include <message_filters/time_synchronizer.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <sensor_msgs/LaserScan.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/message_filter.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <future>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "ispace_mapshare/LocalMapData.h"
#include "ispace_mapshare/PosesAt.h"
#include "ispace_mapshare/ResetSensor.h"
#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/refine/live_global_search.h"
#include "ispace_mapshare/refine/live_robot_fit.h"
#include "ispace_mapshare/refine/sharing_refinement.h"
#include "ispace_mapshare/ros/robot_step.h"

namespace ispace_mapshare {

class SensorPoseNode {
 public:
  SensorPoseNode(ros::NodeHandle nh, ros::NodeHandle pnh);
  ~SensorPoseNode();
  /** \brief setParams() then setRosInterfaces(); false on a fatal error (logged). */
  bool init();
  /** \brief Writes calibration.yaml, sensors_static_tf.launch and sensors.urdf to \a dir. */
  bool saveCalibration(const std::string& dir, std::string& message);

 private:
  bool setParams();
  void setRosInterfaces();
  void onRobotScanWithPose(const sensor_msgs::LaserScan::ConstPtr& scan,
                           const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& pose);
  void onRobotScanTf(const sensor_msgs::LaserScan::ConstPtr& msg);
  void onRobotScan(const sensor_msgs::LaserScan& msg, const Pose2* robot_in_map);
  void onSensorScan(size_t i, const sensor_msgs::LaserScan::ConstPtr& msg);
  void onLocalMap(size_t i, const LocalMapData::ConstPtr& msg);
  /** A new SLAM trajectory: the keyframes take its poses and the sensors are re-evaluated. */
  void onTrajectory(const nav_msgs::Path::ConstPtr& msg);
  /** The trajectory's poses at the stamps this node holds (keyframes, stored robot scans): from
   * the SLAM node's poses_service when it answers (the trajectory topic carries only its RBPF
   * steps), else \a path's own poses at equal stamps (another SLAM). Empty when in another frame. */
  std::map<double, Pose2> trajectoryPoses(const nav_msgs::Path& path);
  /** Local maps that changed (data + grid), then ~sensors with the term inputs. */
  void publishEstimates();
  void publishVisualisation(const ros::TimerEvent&);
  void publishTf(const ros::TimerEvent&);
  bool onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool onReset(ResetSensor::Request& req, ResetSensor::Response& res);
  bool onRefine(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  /** /diagnostics: per sensor its state, scans used and rejected, seconds since its last scan;
   * robot scans used and dropped. */
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& st);
  /** Keeps the robot scan as a keyframe of the joint refinement when the robot moved enough. */
  void recordKeyframe(const RobotScan& scan, const Pose2& robot);
  /** The joint refinement over the keyframes so far; re-broadcasts the sensors on success. */
  bool refine(std::string& message);

  ros::NodeHandle nh_, pnh_;
  std::unique_ptr<tf2_ros::Buffer> tf_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  tf2_ros::TransformBroadcaster tf_pub_;
  ros::Time last_tf_;  ///< the stamp of the last tracking sensors sent on /tf
  tf2_ros::StaticTransformBroadcaster tf_static_pub_;
  std::unique_ptr<message_filters::Subscriber<sensor_msgs::LaserScan>> scan_sub_;
  std::unique_ptr<message_filters::Subscriber<geometry_msgs::PoseWithCovarianceStamped>> pose_sub_;
  std::unique_ptr<message_filters::TimeSynchronizer<sensor_msgs::LaserScan,
                                                    geometry_msgs::PoseWithCovarianceStamped>>
      sync_;
  std::unique_ptr<tf2_ros::MessageFilter<sensor_msgs::LaserScan>> scan_filter_;
  ros::Subscriber trajectory_sub_, map_sub_;
  ros::ServiceClient poses_client_;  ///< the SLAM node's ~poses_at (poses_service)
  size_t trajectories_from_service_ = 0, trajectories_from_path_ = 0;
  GridMap global_map_;  ///< the SLAM node's latest /map (for the global search on ~refine)
  std::vector<ros::Subscriber> sensor_subs_;
  std::vector<ros::Publisher> local_map_pubs_, local_map_data_pubs_;
  std::vector<LocalMap::ConstPtr> published_maps_;
  ros::Publisher sensors_pub_, particles_pub_, markers_pub_;
  ros::ServiceServer save_srv_, reset_srv_, refine_srv_;
  ros::Timer state_timer_, tf_timer_;
  ros::WallTimer diag_timer_;
  std::unique_ptr<diagnostic_updater::Updater> diag_;
  size_t robot_scans_used_ = 0, robot_scans_dropped_ = 0;
  MapSharingParams mp_;
  JointRefineParams refine_params_;  ///< from ~config (the profile's ini), else the defaults
  std::vector<SensorConfig> sensors_;
  std::unique_ptr<MapSharing> sharing_;
  std::unique_ptr<LiveRobotFitter> live_;  ///< with robot_detection and live_robot_fit
  std::unique_ptr<LiveGlobalSearcher> search_;  ///< with live_global_search
  /** The live searches due, on a worker thread (a search of a large map takes a few tenths of a
   * second per sensor: the scan callbacks go on meanwhile); applied by the next robot scan after
   * they finish. */
  std::future<LiveSearchOutcome> search_running_;
  void liveSearch(double stamp);
  std::string sensors_file_, map_frame_, base_frame_, output_dir_, local_maps_source_;
  std::string robot_pose_topic_, trajectory_topic_, poses_service_;
  double robot_max_range_ = 5.0, tf_rate_ = 10.0, state_rate_ = 2.0;
  bool save_on_shutdown_ = true;
  bool live_robot_fit_ = true;
  bool live_global_search_ = true;
  bool refine_on_save_ = true;
  bool resend_static_ = false;
  std::string odom_frame_;
  int max_keyframes_ = 20000;
  int keyframes_per_place_ = 2;  ///< revisits: a place keeps this many keyframes (0 = all)
  KeyframeRecorder keyframes_;
  std::map<double, Pose2> keyframe_poses_;  ///< robot in the map per keyframe (SLAM's latest)
  bool has_keyframe_ = false;
  Pose2 last_keyframe_;
  bool has_last_robot_ = false;
  Pose2 last_robot_;
  bool skipped_since_keyframe_ = false;           ///< a revisit left out since the last keyframe
  double travelled_ = 0.0, turned_ = 0.0;        ///< robot travel since the last keyframe
  size_t keyframes_thinned_ = 0;
  std::vector<bool> static_sent_;
  std::vector<Pose2> static_pose_;
  std::vector<ros::Time> last_sensor_scan_;
  std::vector<Point2> last_scan_world_;
  std::vector<std::vector<int>> matched_cells_;  ///< per sensor, at its last comparison
  std::vector<std::vector<Pose2>> ambiguous_;  ///< per sensor: its two modes after ~refine
};

}  // namespace ispace_mapshare
