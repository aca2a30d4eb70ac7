#include "ispace_mapshare/ros/sensor_pose_node.h"

#include <geometry_msgs/PoseArray.h>
#include <sys/stat.h>
#include <visualization_msgs/MarkerArray.h>

#include <chrono>
#include <cmath>
#include <map>

#include "ispace_mapshare/SensorEstimateArray.h"
#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/node_common.h"
#include "ispace_mapshare/ros/robot_step.h"
#include "ispace_mapshare/ros/visualization.h"
#include "ispace_mapshare/slam/slam_engine.h"

namespace ispace_mapshare {

using namespace ros_util;

SensorPoseNode::SensorPoseNode(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

SensorPoseNode::~SensorPoseNode() {
  if (!sharing_ || !save_on_shutdown_) return;
  std::string msg;
  if (refine_on_save_ && refine(msg)) ROS_INFO("sensor_pose_node: at shutdown %s", msg.c_str());
  if (saveCalibration(output_dir_, msg))
    ROS_INFO("sensor_pose_node: at shutdown %s", msg.c_str());
  else
    ROS_ERROR("sensor_pose_node: at shutdown %s", msg.c_str());
}

namespace {
std::string namespaceOf(const std::string& topic) {
  const auto k = topic.find_last_of('/');
  return k == std::string::npos || k == 0 ? "" : topic.substr(0, k);
}
}  // namespace

bool SensorPoseNode::init() {
  if (!setParams()) return false;
  sharing_ = std::make_unique<MapSharing>(sensors_, mp_);
  if (mp_.detection.enabled && live_robot_fit_) live_ = std::make_unique<LiveRobotFitter>();
  if (live_global_search_) search_ = std::make_unique<LiveGlobalSearcher>();
  static_sent_.assign(sensors_.size(), false);
  static_pose_.assign(sensors_.size(), Pose2{});
  last_sensor_scan_.assign(sensors_.size(), ros::Time());
  published_maps_.assign(sensors_.size(), nullptr);
  matched_cells_.assign(sensors_.size(), {});
  ambiguous_.assign(sensors_.size(), {});
  setRosInterfaces();
  return true;
}

bool SensorPoseNode::setParams() {
  try {
    sensors_file_ = param<std::string>(pnh_, "sensors_file", "");
    if (sensors_file_.empty())
      throw ParamError("parameter '" + pnh_.resolveName("sensors_file") + "' is required");
    sensors_ = loadSensorsYaml(sensors_file_);
    map_frame_ = frameParam(pnh_, "map_frame", "map");
    base_frame_ = frameParam(pnh_, "base_frame", "base_link");
    const std::string mode = param<std::string>(pnh_, "mode", "proposed");
    if (!parseMapSharingMode(mode, mp_.mode))
      throw ParamError("parameter '" + pnh_.resolveName("mode") + "' = '" + mode +
                       "': must be proposed, count_only or none");
    mp_.comparison_distance = positiveParam(pnh_, "comparison_distance", mp_.comparison_distance);
    mp_.filter.num_particles = param<int>(pnh_, "sensor_particles", mp_.filter.num_particles);
    if (mp_.filter.num_particles < 1)
      throw ParamError("parameter '" + pnh_.resolveName("sensor_particles") + "' must be >= 1");
    const int seed = param<int>(pnh_, "seed", 1);
    if (seed < 0) throw ParamError("parameter '" + pnh_.resolveName("seed") + "' must be >= 0");
    mp_.filter.seed = static_cast<uint64_t>(seed);
    // Off by default in the node: with it, the rostest's ~refine put sensor 2 of the paper bag
    // 0.082 m off (0.05 m without); the node's trajectory is its keyframes (0.25 m apart), the
    // replay's one pose per scan. mapshare_replay uses it by default.
    mp_.detection.enabled = param<bool>(pnh_, "robot_detection", false);
    if (pnh_.hasParam("footprint")) mp_.detection.footprint = footprintParam(pnh_, "footprint");
    // With robot_detection: the detections also restart, while the robot maps, the filters of
    // sensors they place elsewhere (refine/live_robot_fit.h).
    live_robot_fit_ = param<bool>(pnh_, "live_robot_fit", true);
    // ... and each comparison of a sensor's filter weighs its scans of the robot since the last.
    mp_.filter.sighting.enabled = param<bool>(pnh_, "filter_sightings", true);
    // Sensors without initial_pose: their static map searched in the robot's map (map_topic)
    // every few seconds while the robot maps (refine/live_global_search.h).
    live_global_search_ = param<bool>(pnh_, "live_global_search", true);
    robot_max_range_ = positiveParam(pnh_, "robot_max_range", 30.0);
    tf_rate_ = positiveParam(pnh_, "tf_rate", 10.0);
    state_rate_ = positiveParam(pnh_, "publish_rate", 2.0);
    robot_pose_topic_ = param<std::string>(pnh_, "robot_pose_topic", "mapshare_slam_node/pose");
    trajectory_topic_ =
        param<std::string>(pnh_, "trajectory_topic", "mapshare_slam_node/trajectory");
    poses_service_ = param<std::string>(pnh_, "poses_service", "mapshare_slam_node/poses_at");
    local_maps_source_ = param<std::string>(pnh_, "local_maps", "scans");
    if (local_maps_source_ != "scans" && local_maps_source_ != "topics")
      throw ParamError("parameter '" + pnh_.resolveName("local_maps") + "' = '" +
                       local_maps_source_ + "': must be scans or topics");
    const char* home = std::getenv("ROS_HOME");
    output_dir_ = param<std::string>(pnh_, "output_dir",
                                     std::string(home ? home : "/tmp") + "/ispace_mapshare");
    save_on_shutdown_ = param<bool>(pnh_, "save_on_shutdown", true);
    refine_on_save_ = param<bool>(pnh_, "refine_on_save", true);
    odom_frame_ = frameParam(pnh_, "odom_frame", "odom");
    // The profile's ini, as the SLAM node's: the refinement's keys and odometry noise (without
    // it the package's defaults, which are not the paper profile's).
    const std::string config = param<std::string>(pnh_, "config", "");
    if (!config.empty()) {
      try {
        refine_params_ = loadJointRefineParams(config);
      } catch (const std::exception& e) {
        throw ParamError("parameter '" + pnh_.resolveName("config") + "': " + e.what());
      }
    }
    max_keyframes_ = param<int>(pnh_, "max_keyframes", max_keyframes_);
    if (max_keyframes_ < 2)
      throw ParamError("parameter '" + pnh_.resolveName("max_keyframes") + "' must be >= 2");
    keyframes_per_place_ = param<int>(pnh_, "keyframes_per_place", keyframes_per_place_);
    if (keyframes_per_place_ < 0)
      throw ParamError("parameter '" + pnh_.resolveName("keyframes_per_place") +
                       "' must be >= 0 (0 = keep every keyframe)");
    for (const auto& s : sensors_)
      if (s.frame == map_frame_ || s.frame == base_frame_)
        throw ParamError("sensor " + std::to_string(s.id) + " frame '" + s.frame +
                         "' collides with the map or base frame");
  } catch (const std::exception& e) {
    ROS_FATAL("sensor_pose_node: %s", e.what());
    return false;
  }
  return true;
}

void SensorPoseNode::setRosInterfaces() {
  tf_ = std::make_unique<tf2_ros::Buffer>(ros::Duration(30.0));
  tf_listener_ = std::make_unique<tf2_ros::TransformListener>(*tf_);
  scan_sub_ =
      std::make_unique<message_filters::Subscriber<sensor_msgs::LaserScan>>(nh_, "scan", 50);
  if (!robot_pose_topic_.empty()) {
    // The SLAM node's pose of each scan, paired by stamp: the very pose the replay uses.
    pose_sub_ = std::make_unique<
        message_filters::Subscriber<geometry_msgs::PoseWithCovarianceStamped>>(
        nh_, robot_pose_topic_, 50);
    sync_ = std::make_unique<decltype(sync_)::element_type>(*scan_sub_, *pose_sub_, 100);
    sync_->registerCallback(&SensorPoseNode::onRobotScanWithPose, this);
  } else {
    scan_filter_ = std::make_unique<tf2_ros::MessageFilter<sensor_msgs::LaserScan>>(
        *scan_sub_, *tf_, map_frame_, 50, nh_);
    scan_filter_->registerCallback(&SensorPoseNode::onRobotScanTf, this);
  }
  if (!trajectory_topic_.empty())
    trajectory_sub_ = nh_.subscribe(trajectory_topic_, 1, &SensorPoseNode::onTrajectory, this);
  if (!trajectory_topic_.empty() && !poses_service_.empty())
    poses_client_ = nh_.serviceClient<PosesAt>(poses_service_);
  for (size_t i = 0; i < sensors_.size(); ++i) {
    if (local_maps_source_ == "scans") {
      sensor_subs_.push_back(nh_.subscribe<sensor_msgs::LaserScan>(
          sensors_[i].scan_topic, 20,
          [this, i](const sensor_msgs::LaserScan::ConstPtr& m) { onSensorScan(i, m); }));
    } else {
      const std::string topic = namespaceOf(sensors_[i].scan_topic) + "/local_map_data";
      sensor_subs_.push_back(nh_.subscribe<LocalMapData>(
          topic, 1, [this, i](const LocalMapData::ConstPtr& m) { onLocalMap(i, m); }));
    }
    const std::string id = std::to_string(sensors_[i].id);
    local_map_pubs_.push_back(pnh_.advertise<nav_msgs::OccupancyGrid>("local_map_" + id, 1, true));
    local_map_data_pubs_.push_back(pnh_.advertise<LocalMapData>("local_map_data_" + id, 1, true));
  }
  sensors_pub_ = pnh_.advertise<SensorEstimateArray>("sensors", 1, true);
  particles_pub_ = pnh_.advertise<geometry_msgs::PoseArray>("sensor_particles", 1);
  markers_pub_ = pnh_.advertise<visualization_msgs::MarkerArray>("markers", 1);
  map_sub_ = nh_.subscribe<nav_msgs::OccupancyGrid>(
      param<std::string>(pnh_, "map_topic", "map"), 1,
      [this](const nav_msgs::OccupancyGrid::ConstPtr& m) {
        try {
          global_map_ = ros_conv::toGridMap(*m);
        } catch (const std::exception& e) {
          ROS_WARN_THROTTLE(30.0, "sensor_pose_node: map ignored: %s", e.what());
        }
      });
  save_srv_ = pnh_.advertiseService("save_calibration", &SensorPoseNode::onSave, this);
  reset_srv_ = pnh_.advertiseService("reset_sensor", &SensorPoseNode::onReset, this);
  refine_srv_ = pnh_.advertiseService("refine", &SensorPoseNode::onRefine, this);
  state_timer_ = nh_.createTimer(ros::Duration(1.0 / state_rate_),
                                 &SensorPoseNode::publishVisualisation, this);
  tf_timer_ = nh_.createTimer(ros::Duration(1.0 / tf_rate_), &SensorPoseNode::publishTf, this);
  diag_ = std::make_unique<diagnostic_updater::Updater>(nh_, pnh_);
  diag_->setHardwareID("ispace_mapshare");
  diag_->add("fixed sensors", this, &SensorPoseNode::diagnose);
  // Wall time: the diagnostics go on when a bag's /clock stops.
  diag_timer_ = nh_.createWallTimer(ros::WallDuration(1.0),
                                    [this](const ros::WallTimerEvent&) { diag_->force_update(); });
  ROS_INFO(
      "sensor_pose_node: %zu sensors from '%s', mode %s, comparison every %.2f m, local maps from "
      "%s, robot pose from %s, frames %s/%s, calibration to '%s'",
      sensors_.size(), sensors_file_.c_str(), toString(mp_.mode), mp_.comparison_distance,
      local_maps_source_.c_str(),
      robot_pose_topic_.empty() ? "tf" : pose_sub_->getTopic().c_str(), map_frame_.c_str(),
      base_frame_.c_str(), output_dir_.c_str());
}

void SensorPoseNode::onSensorScan(size_t i, const sensor_msgs::LaserScan::ConstPtr& msg) {
  last_sensor_scan_[i] = ros::Time::now();
  const std::string why = sensorStep(*sharing_, i, sensors_[i], *msg);
  if (!why.empty())
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: dropping a scan of sensor %d on '%s': %s",
                      sensors_[i].id, sensors_[i].scan_topic.c_str(), why.c_str());
  if (sharing_->localMap(i) != published_maps_[i]) publishEstimates();
}

void SensorPoseNode::onLocalMap(size_t i, const LocalMapData::ConstPtr& msg) {
  last_sensor_scan_[i] = ros::Time::now();
  if (stripLeadingSlash(msg->header.frame_id) != sensors_[i].frame) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: local map in frame '%s', sensor %d is '%s'; dropped",
                      msg->header.frame_id.c_str(), sensors_[i].id, sensors_[i].frame.c_str());
    return;
  }
  try {
    sharing_->setLocalMap(i, ros_conv::fromLocalMapMsg(*msg));
    publishEstimates();
  } catch (const std::exception& e) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: bad local map for sensor %d: %s", sensors_[i].id,
                      e.what());
  }
}

void SensorPoseNode::onRobotScanWithPose(
    const sensor_msgs::LaserScan::ConstPtr& scan,
    const geometry_msgs::PoseWithCovarianceStamped::ConstPtr& pose) {
  Pose2 p;
  if (!ros_conv::fromPoseMsg(pose->pose.pose, p)) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: non-finite robot pose; scan dropped");
    return;
  }
  onRobotScan(*scan, &p);
}

void SensorPoseNode::onRobotScanTf(const sensor_msgs::LaserScan::ConstPtr& msg) {
  onRobotScan(*msg, nullptr);
}

void SensorPoseNode::liveSearch(double stamp) {
  if (search_running_.valid()) {
    if (search_running_.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
    LiveSearchOutcome outcome;
    try {
      outcome = search_running_.get();
    } catch (const std::exception& e) {  // its sensors are planned again at their next time
      ROS_ERROR("sensor_pose_node: live global search failed: %s", e.what());
      search_->abandon();
    }
    for (const LiveSearchEvent& e : search_->apply(*sharing_, outcome))
      if (e.seeded)
        ROS_INFO("sensor_pose_node: sensor %d restarted at (%.2f, %.2f, %.1f deg) from the global "
                 "search (score %.2f; its pose scored %.2f)",
                 sensors_[e.sensor].id, e.modes[0].x, e.modes[0].y, rad2deg(e.modes[0].yaw),
                 e.best_score, e.current_score);
  }
  LiveSearchJob job = search_->plan(*sharing_, stamp, [this] { return global_map_; });
  if (job.empty()) return;
  search_running_ = std::async(std::launch::async, [job = std::move(job)] {
    return LiveGlobalSearcher::run(job);
  });
}

void SensorPoseNode::onRobotScan(const sensor_msgs::LaserScan& msg, const Pose2* robot_in_map) {
  RobotScan scan;
  std::string why;
  // base_link in the map from TF only without the SLAM node's pose; laser on base_link always.
  if (prepareRobotScan(msg, *tf_, robot_in_map ? base_frame_ : map_frame_, base_frame_,
                       robot_max_range_, scan, why) != PrepareStatus::kOk) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: robot scan dropped: %s", why.c_str());
    ++robot_scans_dropped_;
    return;
  }
  ++robot_scans_used_;
  const Pose2 robot = robot_in_map ? *robot_in_map : scan.base_in_fixed;
  const RobotStepResult r = robotStep(scan, nullptr, {}, sharing_.get(), robot);
  recordKeyframe(scan, robot);
  if (live_)
    for (const LiveRobotFitEvent& e : live_->update(*sharing_, scan.scan.stamp))
      if (e.seeded)
        ROS_INFO("sensor_pose_node: sensor %d restarted at (%.2f, %.2f, %.1f deg) from %zu "
                 "detections of the robot (%.2f m from its estimate)", sensors_[e.sensor].id,
                 e.pose.x, e.pose.y, rad2deg(e.pose.yaw), e.detections,
                 std::hypot(e.pose.x - e.before.x, e.pose.y - e.before.y));
  if (search_ && !global_map_.empty()) liveSearch(scan.scan.stamp);
  if (r.compared.empty()) return;
  transformPoints(robot, scan.points_in_base, last_scan_world_);
  std::vector<Point2> local;
  const Calibration cal = sharing_->calibration(map_frame_);
  for (size_t i : r.compared) {
    const auto lm = sharing_->localMap(i);
    const Pose2 est = cal.sensors[i].pose;
    transformPoints(est.inverse(), last_scan_world_, local);
    CorrespondenceParams cp = mp_.filter.comparison.correspondence;
    cp.collect_cells = true;
    matched_cells_[i] = lm ? countCorrespondences(*lm, local, cp).matched_cells : std::vector<int>{};
    ROS_DEBUG("sensor_pose_node: sensor %d comparison %zu: matched %d, state %s", sensors_[i].id,
              sharing_->status(i).comparisons.size(), sharing_->status(i).estimate.matched_cells,
              toString(sharing_->status(i).estimate.state));
  }
  publishEstimates();
}

std::map<double, Pose2> SensorPoseNode::trajectoryPoses(const nav_msgs::Path& path) {
  // The stamps this node holds: its keyframes and every sensor's stored robot scans.
  std::vector<double> stamps;
  for (const auto& kv : keyframe_poses_) stamps.push_back(kv.first);
  for (size_t i = 0; i < sensors_.size(); ++i)
    for (const auto& st : sharing_->storedScans(i)) stamps.push_back(st.first);
  std::map<double, Pose2> by_stamp;
  if (poses_client_) {
    PosesAt srv;
    for (double t : stamps) srv.request.stamps.push_back(ros::Time(t));
    // One retry: a call can fail while the SLAM node (re)connects (seen once in the rostest
    // under a loaded machine).
    const bool answered = poses_client_.call(srv) ||
                          (poses_client_.waitForExistence(ros::Duration(2.0)) &&
                           poses_client_.call(srv));
    if (answered && srv.response.found.size() == stamps.size() &&
        srv.response.poses.size() == stamps.size()) {
      if (stripLeadingSlash(srv.response.frame_id) != map_frame_) {
        ROS_WARN_THROTTLE(30.0, "sensor_pose_node: '%s' answers in frame '%s', not '%s'; the "
                          "trajectory is not used", poses_client_.getService().c_str(),
                          srv.response.frame_id.c_str(), map_frame_.c_str());
        return {};
      }
      Pose2 p;
      for (size_t k = 0; k < stamps.size(); ++k)
        if (srv.response.found[k] && ros_conv::fromPoseMsg(srv.response.poses[k], p))
          by_stamp[stamps[k]] = p;
      ++trajectories_from_service_;
      return by_stamp;
    }
    ROS_WARN_THROTTLE(60.0, "sensor_pose_node: service '%s' did not answer; the poses of '%s' "
                      "at matching stamps are used", poses_client_.getService().c_str(),
                      trajectory_sub_.getTopic().c_str());
  }
  // Another path source, or the service did not answer: the path's own poses at our stamps.
  if (!path.header.frame_id.empty() && stripLeadingSlash(path.header.frame_id) != map_frame_) {
    ROS_WARN_THROTTLE(30.0, "sensor_pose_node: trajectory in frame '%s', not '%s'; not used",
                      path.header.frame_id.c_str(), map_frame_.c_str());
    return {};
  }
  for (const auto& ps : path.poses) {
    Pose2 p;
    if (ros_conv::fromPoseMsg(ps.pose, p)) by_stamp[ps.header.stamp.toSec()] = p;
  }
  ++trajectories_from_path_;
  return by_stamp;
}

void SensorPoseNode::onTrajectory(const nav_msgs::Path::ConstPtr& msg) {
  const std::map<double, Pose2> by_stamp = trajectoryPoses(*msg);
  if (by_stamp.empty()) return;
  for (auto& [stamp, pose] : keyframe_poses_) {  // the keyframes follow the SLAM's best path
    const auto it = by_stamp.find(stamp);
    if (it != by_stamp.end()) pose = it->second;
  }
  sharing_->reevaluate([&by_stamp](double t, Pose2& p) {
    const auto it = by_stamp.find(t);
    if (it == by_stamp.end()) return false;
    p = it->second;
    return true;
  });
  publishEstimates();
}

void SensorPoseNode::publishEstimates() {
  const ros::Time now = ros::Time::now();
  for (size_t i = 0; i < sensors_.size(); ++i) {
    const auto lm = sharing_->localMap(i);
    if (!lm || lm == published_maps_[i]) continue;
    // The map first: the SLAM node needs it when the estimate that refers to it arrives.
    const auto scans = static_cast<uint32_t>(sharing_->status(i).scans);
    local_map_data_pubs_[i].publish(ros_conv::toLocalMapMsg(*lm, sensors_[i].frame, now, scans));
    local_map_pubs_[i].publish(ros_conv::toOccupancyGrid(*lm, sensors_[i].frame, now));
    published_maps_[i] = lm;
  }
  std::map<int, SharedSensor> term;
  for (const SharedSensor& s : sharing_->termSensors()) term[s.id] = s;
  SensorEstimateArray arr;
  arr.header.stamp = now;
  arr.header.frame_id = map_frame_;
  const Calibration cal = sharing_->calibration(map_frame_);
  for (size_t i = 0; i < sensors_.size(); ++i) {
    const auto& st = sharing_->status(i);
    const auto& e = cal.sensors[i];
    ispace_mapshare::SensorEstimate m;
    m.id = e.id;
    m.frame_id = e.frame;
    m.pose.pose = ros_conv::toPoseMsg(e.pose);
    ros_conv::toCovariance6(e.covariance, m.pose.covariance);
    m.state = static_cast<uint8_t>(e.state);  // same numbering as SensorEstimate.msg
    m.comparisons = static_cast<uint32_t>(st.comparisons.size());
    m.matched_cells = static_cast<uint32_t>(std::max(0, e.matched_cells));
    m.match_ratio = static_cast<float>(st.estimate.match_ratio);
    m.slope_diff_deg = static_cast<float>(e.slope_diff_deg);
    const auto it = term.find(e.id);
    const double range = sensors_[i].monitoring_range > 0 ? sensors_[i].monitoring_range
                                                          : mp_.default_monitoring_range;
    ros_conv::termSensorToMsg(it == term.end() ? nullptr : &it->second, range, m);
    arr.sensors.push_back(m);
  }
  sensors_pub_.publish(arr);
}

void SensorPoseNode::publishVisualisation(const ros::TimerEvent&) {
  const ros::Time now = ros::Time::now();
  std_msgs::Header h;
  h.stamp = now;
  h.frame_id = map_frame_;
  geometry_msgs::PoseArray particles;
  particles.header = h;
  visualization_msgs::MarkerArray markers;
  const Calibration cal = sharing_->calibration(map_frame_);
  for (size_t i = 0; i < sensors_.size(); ++i) {
    const auto& e = cal.sensors[i];
    if (last_sensor_scan_[i].isZero())
      ROS_WARN_THROTTLE(
          30.0, "sensor_pose_node: no data from sensor %d yet ('%s')", e.id,
          local_maps_source_ == "scans" ? sensors_[i].scan_topic.c_str() : "its local_map_data");
    else if ((now - last_sensor_scan_[i]).toSec() > 10.0)
      ROS_WARN_THROTTLE(30.0, "sensor_pose_node: sensor %d ('%s') has published nothing for %.0f s",
                        e.id, sensors_[i].scan_topic.c_str(), (now - last_sensor_scan_[i]).toSec());
    if (const auto* f = sharing_->filter(i))
      for (const auto& pt : f->particles()) particles.poses.push_back(ros_conv::toPoseMsg(pt.pose));
    const double range = sensors_[i].monitoring_range > 0 ? sensors_[i].monitoring_range
                                                          : mp_.default_monitoring_range;
    markers.markers.push_back(viz::monitoringRange(h, e.id, e.pose, range));
    markers.markers.push_back(viz::covarianceEllipse(h, e.id, e.pose, e.covariance,
                                                     e.state == SensorState::kUnobservable ||
                                                         e.state == SensorState::kInconsistent));
    markers.markers.push_back(viz::label(h, e.id, e.pose, e.frame + " (" + toString(e.state) + ")"));
    // The search's candidates: the modes restarted on while mapping, or an ambiguous pair.
    const std::vector<Pose2>& modes = sharing_->status(i).search_modes;
    markers.markers.push_back(viz::candidatePoses(h, e.id, modes.empty() ? ambiguous_[i] : modes));
    const auto lm = sharing_->localMap(i);
    if (lm && !matched_cells_[i].empty())  // rviz flags empty lists
      markers.markers.push_back(viz::matchedCells(h, e.id, e.pose, *lm, matched_cells_[i]));
  }
  if (!last_scan_world_.empty()) markers.markers.push_back(viz::robotScan(h, last_scan_world_));
  particles_pub_.publish(particles);
  markers_pub_.publish(markers);
}

void SensorPoseNode::publishTf(const ros::TimerEvent&) {
  const ros::Time now = ros::Time::now();
  const Calibration cal = sharing_->calibration(map_frame_);
  std::vector<geometry_msgs::TransformStamped> dynamic, statics;
  bool resend = resend_static_;
  resend_static_ = false;
  for (size_t i = 0; i < cal.sensors.size(); ++i) {
    const auto& e = cal.sensors[i];
    if (e.state == SensorState::kUnseen) continue;
    geometry_msgs::TransformStamped t;
    t.header.stamp = now;
    t.header.frame_id = map_frame_;
    t.child_frame_id = e.frame;
    t.transform = ros_conv::toTransformMsg(e.pose);
    // Once converged a sensor lives on /tf_static (a frame must not be on both); its entry is
    // refreshed whenever its estimate moves by more than 5 mm or 0.05 deg.
    if (e.state == SensorState::kConverged || e.state == SensorState::kUnobservable ||
        static_sent_[i]) {
      const PoseError d = poseError(e.pose, static_pose_[i]);
      if (!static_sent_[i] || d.xy > 0.005 || d.yaw > deg2rad(0.05)) resend = true;
      static_sent_[i] = true;
      static_pose_[i] = e.pose;
      statics.push_back(t);
    } else {
      dynamic.push_back(t);
    }
  }
  // (Not twice at one stamp: a timer catching up under a bag's /clock; TF_REPEATED_DATA.)
  if (!dynamic.empty() && now != last_tf_) {
    tf_pub_.sendTransform(dynamic);
    last_tf_ = now;
  }
  // All static sensors together in one latched /tf_static message.
  if (resend) tf_static_pub_.sendTransform(statics);
}

bool SensorPoseNode::saveCalibration(const std::string& dir, std::string& message) {
  try {
    ::mkdir(dir.c_str(), 0755);
    const Calibration cal = sharing_->calibration(map_frame_);
    saveCalibrationYaml(dir + "/calibration.yaml", cal);
    writeFileAtomic(dir + "/sensors_static_tf.launch", calibrationToLaunch(cal));
    writeFileAtomic(dir + "/sensors.urdf", calibrationToUrdf(cal));
    int unseen = 0;
    for (const auto& e : cal.sensors) unseen += e.state == SensorState::kUnseen;
    message = "wrote " + dir + "/calibration.yaml, sensors_static_tf.launch, sensors.urdf (" +
              std::to_string(cal.sensors.size() - unseen) + " calibrated, " +
              std::to_string(unseen) + " unseen)";
    return true;
  } catch (const std::exception& e) {
    message = std::string("cannot save the calibration: ") + e.what();
    return false;
  }
}

void SensorPoseNode::recordKeyframe(const RobotScan& scan, const Pose2& robot) {
  constexpr double kLin = 0.25;  // as the RBPF's keyframes (config/*.ini)
  const double kAng = deg2rad(10.0);
  if (has_last_robot_) {
    const Pose2 d = last_robot_.inverse().compose(robot);
    travelled_ += std::hypot(d.x, d.y);
    turned_ += std::fabs(d.yaw);
  }
  has_last_robot_ = true;
  last_robot_ = robot;
  if (has_keyframe_) {
    const Pose2 d = last_keyframe_.inverse().compose(robot);
    if (std::hypot(d.x, d.y) < kLin && std::fabs(d.yaw) < kAng) return;
  }
  // A place the robot drives through again and again keeps keyframes_per_place keyframes (the
  // second pass gives the loop closures); later passes add nothing, so memory follows the
  // building and not the time driven. The odometry factor then spans the travel left out.
  if (keyframes_per_place_ > 0) {
    int here = 0;
    for (const auto& kv : keyframe_poses_) {
      const Pose2 d = kv.second.inverse().compose(robot);
      if (std::hypot(d.x, d.y) < kLin && std::fabs(d.yaw) < kAng && ++here >= keyframes_per_place_)
        break;
    }
    if (here >= keyframes_per_place_) {
      has_keyframe_ = true;
      last_keyframe_ = robot;  // the next candidate is one keyframe spacing further
      skipped_since_keyframe_ = true;
      ++keyframes_thinned_;
      return;
    }
  }
  if (static_cast<int>(keyframes_.size()) >= max_keyframes_) {
    ROS_WARN_THROTTLE(60.0, "sensor_pose_node: %d keyframes kept (max_keyframes): later robot "
                      "scans are not used by ~refine", max_keyframes_);
    return;
  }
  // The odometry between keyframes from TF when there is an odom frame; else the SLAM's path.
  Pose2 odom = robot;
  try {
    const auto t = tf_->lookupTransform(odom_frame_, base_frame_, ros::Time(scan.scan.stamp));
    Pose2 o;
    if (ros_conv::fromTransformMsg(t.transform, o)) odom = o;
  } catch (const tf2::TransformException&) {
    ROS_DEBUG_THROTTLE(10.0, "sensor_pose_node: no %s -> %s at a keyframe: its odometry is the "
                       "SLAM's pose", odom_frame_.c_str(), base_frame_.c_str());
  }
  has_keyframe_ = true;
  last_keyframe_ = robot;
  if (skipped_since_keyframe_)
    keyframes_.add(scan.scan.stamp, odom, scan.points_in_base, travelled_, turned_);
  else
    keyframes_.add(scan.scan.stamp, odom, scan.points_in_base);
  keyframe_poses_[scan.scan.stamp] = robot;
  skipped_since_keyframe_ = false;
  travelled_ = turned_ = 0.0;
}

bool SensorPoseNode::refine(std::string& message) {
  if (mp_.mode == MapSharingMode::kNone) {
    message = "mode none: nothing is refined (the plain FastSLAM baseline)";
    return false;
  }
  const std::vector<std::pair<double, Pose2>> traj(keyframe_poses_.begin(), keyframe_poses_.end());
  const SharingRefinement r =
      refineSharing(*sharing_, keyframes_.keyframes(), traj, refine_params_, false);
  if (!r.ran) {
    message = "joint refinement not run: " + r.skipped;
    return false;
  }
  // Sensors inconsistent or without a guess: searched in the SLAM node's map.
  const std::vector<Relocation> reloc =
      relocateSensors(*sharing_, r, keyframes_.keyframes(), global_map_, refine_params_);
  int refined = 0, unobservable = 0, inconsistent = 0;
  for (const RefinedSensor& s : r.result.sensors) {
    refined += s.refined;
    unobservable += s.refined && !s.observable;
    inconsistent += s.refined && !s.consistent;
  }
  int placed = 0;
  for (const Relocation& x : reloc) {
    placed += x.state != SensorState::kInconsistent;
    ambiguous_.at(x.index).clear();  // rviz shows both modes of an ambiguous sensor
    if (x.state == SensorState::kAmbiguous)
      for (const SearchCandidate* c : {&x.search.best, &x.search.second})
        if (c->found) ambiguous_[x.index].push_back(c->pose);
  }
  resend_static_ = true;  // the refined sensors go out on /tf_static now, not at the next tick
  publishEstimates();    // (the timers stop with a bag's /clock)
  publishTf(ros::TimerEvent{});
  char buf[400];
  std::snprintf(buf, sizeof(buf),
                "joint refinement: %zu keyframes, %zu scan pairs (%zu loop closures; the loop "
                "search closed %zu of %zu matches), %d sensors "
                "refined (%d unobservable, %d inconsistent), %d of %zu placed by the global search%s, "
                "in %.2f s",
                r.result.keyframes.size(), r.result.scan_pairs, r.result.loop_pairs,
                r.result.loop_search.closures, r.result.loop_search.matches, refined,
                unobservable, inconsistent, placed, reloc.size(),
                global_map_.empty() ? " (no map received yet)" : "", r.result.seconds);
  message = buf;
  if (r.path_rejected)  // the map-spread guard's choice (choosePath)
    message += std::string("; the refined path spread the map more: the sensors are fitted to the ") +
               (r.path_from_loops ? "loop search's graph's" : "SLAM's") + " path";
  const OdometryCalibration& oc = r.result.odometry;
  if (oc.estimated) {
    std::snprintf(buf, sizeof(buf),
                  "; the odometry reads distances %+.2f %% (+- %.2f), drifts %+.3f deg/m (+- "
                  "%.3f), reads rotations %+.2f %% (+- %.2f)",
                  100.0 * oc.scale_error, 100.0 * oc.scale_error_std, rad2deg(oc.drift),
                  rad2deg(oc.drift_std), 100.0 * oc.rotation_scale_error,
                  100.0 * oc.rotation_scale_error_std);
    message += buf;
  }
  return true;
}

void SensorPoseNode::diagnose(diagnostic_updater::DiagnosticStatusWrapper& st) {
  const ros::Time now = ros::Time::now();
  const Calibration cal = sharing_->calibration(map_frame_);
  int silent = 0, untrusted = 0;
  for (size_t i = 0; i < cal.sensors.size(); ++i) {
    const auto& e = cal.sensors[i];
    const SensorStatus& s = sharing_->status(i);
    const double age = last_sensor_scan_[i].isZero() ? -1.0 : (now - last_sensor_scan_[i]).toSec();
    silent += age < 0.0 || age > 10.0;
    untrusted += e.state == SensorState::kUnobservable || e.state == SensorState::kInconsistent;
    st.addf(e.frame, "%s, %zu scans (%zu rejected), %zu comparisons, last scan %.1f s ago",
            toString(e.state), s.scans, s.rejected_scans, s.comparisons.size(), age);
  }
  st.add("robot scans used", robot_scans_used_);
  st.add("robot scans dropped", robot_scans_dropped_);
  st.add("keyframes for ~refine", keyframes_.size());
  st.add("keyframes left out (revisited places)", keyframes_thinned_);
  st.add("trajectories (poses from ~poses_at)", trajectories_from_service_);
  st.add("trajectories (poses of the path)", trajectories_from_path_);
  if (untrusted > 0)
    st.summaryf(diagnostic_msgs::DiagnosticStatus::WARN, "%d sensor(s) unobservable or inconsistent",
                untrusted);
  else if (silent > 0)
    st.summaryf(diagnostic_msgs::DiagnosticStatus::WARN, "%d sensor(s) silent for 10 s", silent);
  else
    st.summary(diagnostic_msgs::DiagnosticStatus::OK, "calibrating");
}

bool SensorPoseNode::onRefine(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  res.success = refine(res.message);
  ROS_INFO("sensor_pose_node: %s", res.message.c_str());
  return true;
}

bool SensorPoseNode::onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  std::string refined;
  if (refine_on_save_ && refine(refined)) ROS_INFO("sensor_pose_node: %s", refined.c_str());
  res.success = saveCalibration(output_dir_, res.message);
  if (res.success) {
    ROS_INFO("sensor_pose_node: %s", res.message.c_str());
  } else {
    ROS_ERROR("sensor_pose_node: %s", res.message.c_str());
  }
  return true;
}

bool SensorPoseNode::onReset(ResetSensor::Request& req, ResetSensor::Response& res) {
  for (size_t i = 0; i < sensors_.size(); ++i) {
    if (sensors_[i].id != req.id) continue;
    sharing_->resetSensor(i);
    static_sent_[i] = false;
    matched_cells_[i].clear();
    ambiguous_[i].clear();
    publishEstimates();
    res.success = true;
    res.message = "sensor " + std::to_string(req.id) + " re-initialised around its initial guess";
    return true;
  }
  res.success = false;
  res.message = "unknown sensor id " + std::to_string(req.id);
  return true;
}

}  // namespace ispace_mapshare
