#include "ispace_mapshare/ros/slam_node.h"

#include <geometry_msgs/PoseArray.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <nav_msgs/MapMetaData.h>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/map_io.h"
#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/node_common.h"
#include "ispace_mapshare/ros/robot_step.h"

namespace ispace_mapshare {

using namespace ros_util;

SlamNode::SlamNode(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

SlamNode::~SlamNode() {
  if (!slam_ || !save_on_shutdown_ || !have_pose_) return;
  std_srvs::Trigger::Request req;
  std_srvs::Trigger::Response res;
  onSaveMap(req, res);
  if (res.success)
    ROS_INFO("mapshare_slam_node: at shutdown %s", res.message.c_str());
  else
    ROS_ERROR("mapshare_slam_node: at shutdown %s", res.message.c_str());
}

bool SlamNode::init() {
  if (!setParams()) return false;
  setRosInterfaces();
  return true;
}

bool SlamNode::setParams() {
  SlamEngineParams p;
  try {
    p.ini_file = param<std::string>(
        pnh_, "config", std::string(ISPACE_MAPSHARE_SHARE_DIR) + "/config/real.ini");
    p.particles = param<int>(pnh_, "particles", 0);
    if (p.particles < 0)
      throw ParamError("parameter '" + pnh_.resolveName("particles") +
                       "' must be >= 0 (0 = the ini's)");
    const int seed = param<int>(pnh_, "seed", 1);
    if (seed < 0) throw ParamError("parameter '" + pnh_.resolveName("seed") + "' must be >= 0");
    p.seed = static_cast<uint64_t>(seed);
    max_range_ = p.robot_max_range = positiveParam(pnh_, "max_range", 30.0);
    p.distributed_sensor_term = param<bool>(pnh_, "distributed_sensor_term", true);
    map_frame_ = frameParam(pnh_, "map_frame", "map");
    odom_frame_ = frameParam(pnh_, "odom_frame", "odom");
    base_frame_ = frameParam(pnh_, "base_frame", "base_link");
    if (map_frame_ == odom_frame_ || odom_frame_ == base_frame_ || map_frame_ == base_frame_)
      throw ParamError("map_frame, odom_frame and base_frame must be distinct (got '" + map_frame_ +
                       "', '" + odom_frame_ + "', '" + base_frame_ + "')");
    map_period_ = positiveParam(pnh_, "map_update_interval", 2.0);
    tf_period_ = positiveParam(pnh_, "transform_publish_period", 0.05);
    tf_delay_ = param<double>(pnh_, "transform_tolerance", 0.1);
    map_prefix_ = param<std::string>(pnh_, "map_file_prefix", "map");
    save_on_shutdown_ = param<bool>(pnh_, "save_on_shutdown", true);
    companion_ = param<std::string>(pnh_, "companion", "sensor_pose_node");
    const std::string sensors_file = param<std::string>(pnh_, "sensors_file", "");
    if (!sensors_file.empty())
      for (const auto& s : loadSensorsYaml(sensors_file)) shared_[s.id].term.id = s.id;
    slam_ = std::make_unique<SlamEngine>(p);
    if (p.distributed_sensor_term && !shared_.empty() && !slam_->hasDistributedSensorsMap())
      throw ParamError("parameter '" + pnh_.resolveName("sensors_file") +
                       "' asks for the distributed-sensor term, but the ini '" + p.ini_file +
                       "' has no 'distributedSensorsMap_count = 1' in [MappingApplication]");
  } catch (const std::exception& e) {
    ROS_FATAL("mapshare_slam_node: %s", e.what());
    return false;
  }
  ROS_INFO("mapshare_slam_node: ini '%s', %zu particles, frames %s -> %s -> %s, range %.1f m, %s",
           p.ini_file.c_str(), slam_->particlePoses().size(), map_frame_.c_str(),
           odom_frame_.c_str(), base_frame_.c_str(), max_range_,
           slam_->hasDistributedSensorsMap() && !shared_.empty() ? "distributed-sensor term on"
                                                                 : "plain FastSLAM");
  return true;
}

void SlamNode::setRosInterfaces() {
  tf_ = std::make_unique<tf2_ros::Buffer>(ros::Duration(30.0));
  tf_listener_ = std::make_unique<tf2_ros::TransformListener>(*tf_);
  scan_sub_ =
      std::make_unique<message_filters::Subscriber<sensor_msgs::LaserScan>>(nh_, "scan", 20);
  scan_filter_ = std::make_unique<tf2_ros::MessageFilter<sensor_msgs::LaserScan>>(
      *scan_sub_, *tf_, odom_frame_, 50, nh_);
  scan_filter_->registerCallback(&SlamNode::onScan, this);
  scan_filter_->registerFailureCallback(
      [this](const sensor_msgs::LaserScan::ConstPtr& m,
             tf2_ros::filter_failure_reasons::FilterFailureReason reason) {
        // OutTheBack: the scan is older than every transform kept; Unknown: the filter's queue
        // overflowed before the transform came (the node too slow, or no odometry at all).
        const char* why = reason == tf2_ros::filter_failure_reasons::OutTheBack
                              ? "older than the transforms kept"
                          : reason == tf2_ros::filter_failure_reasons::EmptyFrameID
                              ? "empty frame_id"
                              : "no transform before the queue filled";
        ROS_WARN_THROTTLE(10.0, "mapshare_slam_node: scan dropped: %s (%s <- '%s' at its stamp; "
                                "odometry?)",
                          why, odom_frame_.c_str(), m->header.frame_id.c_str());
        ++drops_[why];
      });
  for (const auto& [id_, sh] : shared_) {
    const int id = id_;
    local_map_subs_.push_back(nh_.subscribe<LocalMapData>(
        companion_ + "/local_map_data_" + std::to_string(id), 1,
        [this, id](const LocalMapData::ConstPtr& m) { onLocalMap(id, m); }));
  }
  if (!shared_.empty())
    sensors_sub_ = nh_.subscribe(companion_ + "/sensors", 1, &SlamNode::onSensors, this);
  map_pub_ = nh_.advertise<nav_msgs::OccupancyGrid>("map", 1, true);
  meta_pub_ = nh_.advertise<nav_msgs::MapMetaData>("map_metadata", 1, true);
  pose_pub_ = pnh_.advertise<geometry_msgs::PoseWithCovarianceStamped>("pose", 50);
  cloud_pub_ = pnh_.advertise<geometry_msgs::PoseArray>("particlecloud", 2);
  path_pub_ = pnh_.advertise<nav_msgs::Path>("path", 1, true);
  trajectory_pub_ = pnh_.advertise<nav_msgs::Path>("trajectory", 1, true);
  save_srv_ = pnh_.advertiseService("save_map", &SlamNode::onSaveMap, this);
  poses_srv_ = pnh_.advertiseService("poses_at", &SlamNode::onPosesAt, this);
  map_timer_ = nh_.createTimer(ros::Duration(map_period_), &SlamNode::publishMap, this);
  tf_timer_ = nh_.createTimer(ros::Duration(tf_period_), &SlamNode::publishTf, this);
  watchdog_ = nh_.createTimer(ros::Duration(5.0), [this](const ros::TimerEvent&) {
    if (last_scan_.isZero() || (ros::Time::now() - last_scan_).toSec() > 5.0)
      ROS_WARN_THROTTLE(30.0, "mapshare_slam_node: no usable scan on '%s' for 5 s",
                        scan_sub_->getTopic().c_str());
  });
  path_.header.frame_id = map_frame_;
  diag_ = std::make_unique<diagnostic_updater::Updater>(nh_, pnh_);
  diag_->setHardwareID("ispace_mapshare");
  diag_->add("robot SLAM", this, &SlamNode::diagnose);
  // Wall time: the diagnostics go on when a bag's /clock stops.
  diag_timer_ = nh_.createWallTimer(ros::WallDuration(1.0),
                                    [this](const ros::WallTimerEvent&) { diag_->force_update(); });
}

void SlamNode::diagnose(diagnostic_updater::DiagnosticStatusWrapper& st) {
  const double since = last_scan_.isZero() ? -1.0 : (ros::Time::now() - last_scan_).toSec();
  size_t dropped = 0;
  for (const auto& [reason, n] : drops_) {
    st.add("dropped: " + reason, n);
    dropped += n;
  }
  st.add("scans used", used_);
  st.add("scans dropped", dropped);
  st.add("RBPF steps", slam_ ? slam_->keyframes() : 0);
  if (slam_)
    st.addf("proposals fitted", "%zu for %zu particle draws", slam_->proposalFits().first,
            slam_->proposalFits().second);
  if (slam_)
    st.addf("wheel slips corrected", "%zu of %zu scans between steps (track_scans)",
            slam_->trackedScans().second, slam_->trackedScans().first);
  st.add("seconds since the last scan", since);
  st.add("scan topic", scan_sub_ ? scan_sub_->getTopic() : std::string());
  if (used_ == 0)
    st.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no robot scan used yet");
  else if (since > 5.0)
    st.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no usable robot scan for 5 s");
  else if (dropped > used_ / 10)
    st.summary(diagnostic_msgs::DiagnosticStatus::WARN, "more than 10 % of the robot scans dropped");
  else
    st.summary(diagnostic_msgs::DiagnosticStatus::OK, "mapping");
}

void SlamNode::onSensors(const SensorEstimateArray::ConstPtr& msg) {
  std::lock_guard<std::mutex> lk(mutex_);
  for (const auto& m : msg->sensors) {
    auto it = shared_.find(m.id);
    if (it == shared_.end()) {
      ROS_WARN_THROTTLE(30.0, "mapshare_slam_node: estimate for unknown sensor id %d ignored",
                        m.id);
      continue;
    }
    SharedSensor s;
    if (!ros_conv::termSensorFromMsg(m, it->second.map, s)) {
      ROS_WARN_THROTTLE(10.0, "mapshare_slam_node: non-finite estimate of sensor %d ignored", m.id);
      continue;
    }
    it->second.term = s;
  }
}

void SlamNode::onLocalMap(int id, const LocalMapData::ConstPtr& msg) {
  try {
    auto map = ros_conv::fromLocalMapMsg(*msg);
    std::lock_guard<std::mutex> lk(mutex_);
    shared_[id].map = map;
    shared_[id].term.map = map;
  } catch (const std::exception& e) {
    ROS_WARN_THROTTLE(10.0, "mapshare_slam_node: bad local map of sensor %d: %s", id, e.what());
  }
}

std::vector<SharedSensor> SlamNode::termSensors() const {
  std::lock_guard<std::mutex> lk(mutex_);
  std::vector<SharedSensor> out;
  for (const auto& [id, sh] : shared_) out.push_back(sh.term);
  return out;
}

void SlamNode::onScan(const sensor_msgs::LaserScan::ConstPtr& msg) {
  RobotScan scan;
  std::string why;
  if (prepareRobotScan(*msg, *tf_, odom_frame_, base_frame_, max_range_, scan, why) !=
      PrepareStatus::kOk) {
    ROS_WARN_THROTTLE(10.0, "mapshare_slam_node: scan dropped: %s", why.c_str());
    ++drops_[why.substr(0, why.find(':'))];
    return;
  }
  if (msg->header.stamp <= last_stamp_) {
    ROS_WARN_THROTTLE(10.0, "mapshare_slam_node: scan dropped: out of order (not after the "
                            "previous one)");
    ++drops_["out of order"];
    return;
  }
  last_stamp_ = msg->header.stamp;
  last_scan_ = ros::Time::now();
  ++used_;
  const RobotStepResult r = robotStep(scan, slam_.get(), termSensors(), nullptr);
  {
    std::lock_guard<std::mutex> lk(mutex_);
    map_to_odom_ = slam_->mapToOdom();
    have_pose_ = true;
  }
  // The pose of this very scan: the companion pairs it with the scan by stamp.
  geometry_msgs::PoseWithCovarianceStamped pm;
  pm.header.stamp = msg->header.stamp;
  pm.header.frame_id = map_frame_;
  pm.pose.pose = ros_conv::toPoseMsg(r.pose);
  ros_conv::toCovariance6(slam_->poseCovariance(), pm.pose.covariance);
  pose_pub_.publish(pm);
  if (r.slam_ran) {
    geometry_msgs::PoseArray cloud;
    cloud.header = pm.header;
    for (const auto& q : slam_->particlePoses()) cloud.poses.push_back(ros_conv::toPoseMsg(q));
    cloud_pub_.publish(cloud);
    geometry_msgs::PoseStamped ps;
    ps.header = pm.header;
    ps.pose = pm.pose.pose;
    path_.poses.push_back(ps);
    path_.header.stamp = msg->header.stamp;
    path_pub_.publish(path_);
  }
}

void SlamNode::publishTrajectory() {
  nav_msgs::Path t;
  t.header.frame_id = map_frame_;
  t.header.stamp = last_stamp_;
  for (const auto& [stamp, pose] : slam_->keyframeTrajectory()) {
    geometry_msgs::PoseStamped ps;
    ps.header.frame_id = map_frame_;
    ps.header.stamp = ros::Time(stamp);
    ps.pose = ros_conv::toPoseMsg(pose);
    t.poses.push_back(ps);
  }
  trajectory_pub_.publish(t);
}

void SlamNode::publishTf(const ros::TimerEvent&) {
  Pose2 m2o;
  {
    std::lock_guard<std::mutex> lk(mutex_);
    if (!have_pose_) return;
    m2o = map_to_odom_;
  }
  geometry_msgs::TransformStamped t;
  t.header.stamp =
      ros::Time::now() + ros::Duration(tf_delay_);  // valid a little ahead, like gmapping
  // Under a bag's /clock (100 Hz) a timer that falls behind fires twice at one time: the same
  // stamp again makes every listener print TF_REPEATED_DATA (seen with a bag played at 4x).
  if (t.header.stamp == last_tf_) return;
  last_tf_ = t.header.stamp;
  t.header.frame_id = map_frame_;
  t.child_frame_id = odom_frame_;
  t.transform = ros_conv::toTransformMsg(m2o);
  tf_pub_.sendTransform(t);
}

void SlamNode::publishMap(const ros::TimerEvent&) {
  if (!have_pose_) return;
  publishTrajectory();
  const GridMap g = slam_->map();
  if (g.empty()) return;
  nav_msgs::OccupancyGrid m;
  m.header.stamp = ros::Time::now();
  m.header.frame_id = map_frame_;
  m.info.map_load_time = m.header.stamp;
  m.info.resolution = static_cast<float>(g.resolution);
  m.info.width = g.width;
  m.info.height = g.height;
  m.info.origin.position.x = g.origin_x;
  m.info.origin.position.y = g.origin_y;
  m.info.origin.orientation.w = 1.0;
  m.data.resize(g.occupancy.size());
  for (size_t i = 0; i < g.occupancy.size(); ++i)
    m.data[i] = static_cast<int8_t>(trinary(g.occupancy[i]));
  map_pub_.publish(m);
  meta_pub_.publish(m.info);
}

bool SlamNode::onPosesAt(PosesAt::Request& req, PosesAt::Response& res) {
  std::vector<double> stamps;
  stamps.reserve(req.stamps.size());
  for (const ros::Time& t : req.stamps) stamps.push_back(t.toSec());
  std::vector<Pose2> poses;
  const std::vector<bool> found = slam_->posesAt(stamps, poses);
  res.frame_id = map_frame_;
  res.found.assign(found.begin(), found.end());
  res.poses.resize(poses.size());
  for (size_t i = 0; i < poses.size(); ++i) res.poses[i] = ros_conv::toPoseMsg(poses[i]);
  return true;
}

bool SlamNode::onSaveMap(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  try {
    const GridMap g = slam_->map();
    if (g.empty()) throw std::runtime_error("no map yet");
    saveMapServerMap(g, map_prefix_);
    publishTrajectory();  // the companion re-evaluates the sensors in this very map
    res.success = true;
    res.message = "wrote " + map_prefix_ + ".pgm and " + map_prefix_ + ".yaml";
  } catch (const std::exception& e) {
    res.success = false;
    res.message = std::string("cannot save the map: ") + e.what();
  }
  return true;
}

}  // namespace ispace_mapshare
