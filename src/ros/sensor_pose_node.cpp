#include "ispace_mapshare/ros/sensor_pose_node.h"

#include <geometry_msgs/PoseArray.h>
#include <sys/stat.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>

#include "ispace_mapshare/SensorEstimateArray.h"
#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/node_common.h"

namespace ispace_mapshare {

using namespace ros_util;

SensorPoseNode::SensorPoseNode(ros::NodeHandle nh, ros::NodeHandle pnh) : nh_(nh), pnh_(pnh) {}

namespace {
std::string namespaceOf(const std::string& topic) {
  const auto k = topic.find_last_of('/');
  return k == std::string::npos || k == 0 ? "" : topic.substr(0, k);
}
}  // namespace

bool SensorPoseNode::init() {
  MapSharingParams mp;
  std::string sensors_file, mode;
  double tf_rate, state_rate;
  try {
    sensors_file = param<std::string>(pnh_, "sensors_file", "");
    if (sensors_file.empty())
      throw ParamError("parameter '" + pnh_.resolveName("sensors_file") + "' is required");
    sensors_ = loadSensorsYaml(sensors_file);
    map_frame_ = frameParam(pnh_, "map_frame", "map");
    base_frame_ = frameParam(pnh_, "base_frame", "base_link");
    mode = param<std::string>(pnh_, "mode", "proposed");
    if (!parseMapSharingMode(mode, mp.mode))
      throw ParamError("parameter '" + pnh_.resolveName("mode") + "' = '" + mode +
                       "': must be proposed, count_only or none");
    mp.comparison_distance = positiveParam(pnh_, "comparison_distance", mp.comparison_distance);
    mp.filter.num_particles = param<int>(pnh_, "sensor_particles", mp.filter.num_particles);
    if (mp.filter.num_particles < 1)
      throw ParamError("parameter '" + pnh_.resolveName("sensor_particles") + "' must be >= 1");
    mp.filter.seed = static_cast<uint64_t>(param<int>(pnh_, "seed", 1));
    robot_max_range_ = positiveParam(pnh_, "robot_max_range", 5.0);
    tf_rate = positiveParam(pnh_, "tf_rate", 10.0);
    state_rate = positiveParam(pnh_, "publish_rate", 2.0);
    local_maps_source_ = param<std::string>(pnh_, "local_maps", "scans");
    if (local_maps_source_ != "scans" && local_maps_source_ != "topics")
      throw ParamError("parameter '" + pnh_.resolveName("local_maps") + "' = '" +
                       local_maps_source_ + "': must be scans or topics");
    const char* home = std::getenv("ROS_HOME");
    output_dir_ = param<std::string>(pnh_, "output_dir",
                                     std::string(home ? home : "/tmp") + "/ispace_mapshare");
    for (const auto& s : sensors_)
      if (s.frame == map_frame_ || s.frame == base_frame_)
        throw ParamError("sensor " + std::to_string(s.id) + " frame '" + s.frame +
                         "' collides with the map or base frame");
  } catch (const std::exception& e) {
    ROS_FATAL("sensor_pose_node: %s", e.what());
    return false;
  }
  sharing_ = std::make_unique<MapSharing>(sensors_, mp);
  static_sent_.assign(sensors_.size(), false);
  static_pose_.assign(sensors_.size(), Pose2{});
  last_sensor_scan_.assign(sensors_.size(), ros::Time());
  local_map_published_.assign(sensors_.size(), 0);

  tf_ = std::make_unique<tf2_ros::Buffer>(ros::Duration(30.0));
  tf_listener_ = std::make_unique<tf2_ros::TransformListener>(*tf_);
  scan_sub_ =
      std::make_unique<message_filters::Subscriber<sensor_msgs::LaserScan>>(nh_, "scan", 20);
  scan_filter_ = std::make_unique<tf2_ros::MessageFilter<sensor_msgs::LaserScan>>(
      *scan_sub_, *tf_, map_frame_, 50, nh_);
  scan_filter_->registerCallback(&SensorPoseNode::onRobotScan, this);
  scan_filter_->registerFailureCallback(
      [this](const sensor_msgs::LaserScan::ConstPtr& m,
             tf2_ros::filter_failure_reasons::FilterFailureReason) {
        ROS_WARN_THROTTLE(10.0,
                          "sensor_pose_node: no transform %s <- %s for a robot scan (is the SLAM "
                          "node running?); dropped",
                          map_frame_.c_str(), m->header.frame_id.c_str());
      });
  for (size_t i = 0; i < sensors_.size(); ++i) {
    if (local_maps_source_ == "scans") {
      sensor_subs_.push_back(nh_.subscribe<sensor_msgs::LaserScan>(
          sensors_[i].scan_topic, 10,
          [this, i](const sensor_msgs::LaserScan::ConstPtr& m) { onSensorScan(i, m); }));
    } else {
      const std::string topic = namespaceOf(sensors_[i].scan_topic) + "/local_map";
      sensor_subs_.push_back(nh_.subscribe<nav_msgs::OccupancyGrid>(
          topic, 1, [this, i](const nav_msgs::OccupancyGrid::ConstPtr& m) { onLocalMap(i, m); }));
    }
    local_map_pubs_.push_back(pnh_.advertise<nav_msgs::OccupancyGrid>(
        "local_map_" + std::to_string(sensors_[i].id), 1, true));
  }
  sensors_pub_ = pnh_.advertise<SensorEstimateArray>("sensors", 1, true);
  particles_pub_ = pnh_.advertise<geometry_msgs::PoseArray>("sensor_particles", 1);
  markers_pub_ = pnh_.advertise<visualization_msgs::MarkerArray>("markers", 1);
  save_srv_ = pnh_.advertiseService("save_calibration", &SensorPoseNode::onSave, this);
  reset_srv_ = pnh_.advertiseService("reset_sensor", &SensorPoseNode::onReset, this);
  state_timer_ =
      nh_.createTimer(ros::Duration(1.0 / state_rate), &SensorPoseNode::publishState, this);
  tf_timer_ = nh_.createTimer(ros::Duration(1.0 / tf_rate), &SensorPoseNode::publishTf, this);
  ROS_INFO(
      "sensor_pose_node: %zu sensors from '%s', mode %s, comparison every %.2f m, local maps from "
      "%s, "
      "frames %s/%s, calibration to '%s'",
      sensors_.size(), sensors_file.c_str(), toString(mp.mode), mp.comparison_distance,
      local_maps_source_.c_str(), map_frame_.c_str(), base_frame_.c_str(), output_dir_.c_str());
  return true;
}

void SensorPoseNode::onSensorScan(size_t i, const sensor_msgs::LaserScan::ConstPtr& msg) {
  last_sensor_scan_[i] = ros::Time::now();
  std::string frame = msg->header.frame_id;
  if (!frame.empty() && frame[0] == '/') frame = frame.substr(1);
  if (frame != sensors_[i].frame) {
    ROS_WARN_THROTTLE(
        10.0, "sensor_pose_node: scan on '%s' is in frame '%s', sensor %d is '%s'; dropped",
        sensors_[i].scan_topic.c_str(), frame.c_str(), sensors_[i].id, sensors_[i].frame.c_str());
    return;
  }
  const ScanError e = sharing_->addSensorScan(i, ros_conv::fromROS(*msg));
  if (e != ScanError::kOk)
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: dropping a scan of sensor %d: %s", sensors_[i].id,
                      toString(e));
}

void SensorPoseNode::onLocalMap(size_t i, const nav_msgs::OccupancyGrid::ConstPtr& msg) {
  last_sensor_scan_[i] = ros::Time::now();
  try {
    sharing_->setLocalMap(
        i, ros_conv::fromOccupancyGrid(*msg, LocalMapBuilderParams::staticDefaults()));
  } catch (const std::exception& e) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: bad local map for sensor %d: %s", sensors_[i].id,
                      e.what());
  }
}

void SensorPoseNode::onRobotScan(const sensor_msgs::LaserScan::ConstPtr& msg) {
  LaserScan2D scan;
  Pose2 robot, laser;
  std::string why;
  if (!prepareRobotScan(*msg, *tf_, map_frame_, base_frame_, scan, robot, laser, why)) {
    ROS_WARN_THROTTLE(10.0, "sensor_pose_node: robot scan dropped: %s", why.c_str());
    return;
  }
  const auto pts = scanToPoints(scan, laser, robot_max_range_);
  const auto compared = sharing_->onRobotScan(msg->header.stamp.toSec(), robot, pts);
  if (!compared.empty()) transformPoints(robot, pts, last_scan_world_);
  for (size_t i : compared) {
    const auto& st = sharing_->status(i);
    ROS_DEBUG("sensor_pose_node: sensor %d comparison %zu: matched %d, state %s", sensors_[i].id,
              st.comparisons.size(), st.estimate.matched_cells, toString(st.estimate.state));
  }
}

void SensorPoseNode::publishState(const ros::TimerEvent&) {
  const ros::Time now = ros::Time::now();
  SensorEstimateArray arr;
  arr.header.stamp = now;
  arr.header.frame_id = map_frame_;
  geometry_msgs::PoseArray particles;
  particles.header = arr.header;
  visualization_msgs::MarkerArray markers;
  const Calibration cal = sharing_->calibration(map_frame_);
  for (size_t i = 0; i < sensors_.size(); ++i) {
    const auto& st = sharing_->status(i);
    const auto& e = cal.sensors[i];
    if (!last_sensor_scan_[i].isZero() && (now - last_sensor_scan_[i]).toSec() > 10.0)
      ROS_WARN_THROTTLE(30.0, "sensor_pose_node: sensor %d ('%s') has published nothing for %.0f s",
                        e.id, sensors_[i].scan_topic.c_str(), (now - last_sensor_scan_[i]).toSec());
    else if (last_sensor_scan_[i].isZero())
      ROS_WARN_THROTTLE(
          30.0, "sensor_pose_node: no data from sensor %d yet ('%s')", e.id,
          local_maps_source_ == "scans" ? sensors_[i].scan_topic.c_str() : "its local_map");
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
    arr.sensors.push_back(m);
    if (const auto* f = sharing_->filter(i))
      for (const auto& pt : f->particles()) particles.poses.push_back(ros_conv::toPoseMsg(pt.pose));
    // The local map the comparisons use, for the SLAM node's term and for rviz.
    const auto lm = sharing_->localMap(i);
    if (lm && (local_map_published_[i] != st.scans || st.scans == 0)) {
      local_map_pubs_[i].publish(ros_conv::toOccupancyGrid(*lm, e.frame, now));
      local_map_published_[i] = st.scans;
    }
    // Markers: monitoring range, label, matched cells (blue) of the last comparison.
    visualization_msgs::Marker ring;
    ring.header = arr.header;
    ring.ns = "monitoring_range";
    ring.id = e.id;
    ring.type = visualization_msgs::Marker::LINE_STRIP;
    ring.scale.x = 0.03;
    ring.color.b = 1.0;
    ring.color.a = 0.6;
    ring.pose.orientation.w = 1.0;
    const double range = sensors_[i].monitoring_range > 0 ? sensors_[i].monitoring_range : 5.0;
    for (int k = 0; k <= 72; ++k) {
      geometry_msgs::Point p;
      p.x = e.pose.x + range * std::cos(k * kPi / 36);
      p.y = e.pose.y + range * std::sin(k * kPi / 36);
      ring.points.push_back(p);
    }
    markers.markers.push_back(ring);
    visualization_msgs::Marker label;
    label.header = arr.header;
    label.ns = "labels";
    label.id = e.id;
    label.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    label.pose = ros_conv::toPoseMsg(e.pose);
    label.pose.position.z = 0.5;
    label.scale.z = 0.3;
    label.color.r = label.color.g = label.color.b = label.color.a = 1.0;
    label.text = e.frame + " (" + toString(e.state) + ")";
    markers.markers.push_back(label);
    if (lm) {
      visualization_msgs::Marker cells;
      cells.header = arr.header;
      cells.ns = "matched_cells";
      cells.id = e.id;
      cells.type = visualization_msgs::Marker::CUBE_LIST;
      cells.scale.x = cells.scale.y = lm->resolution();
      cells.scale.z = 0.02;
      cells.color.b = 1.0;
      cells.color.a = 0.9;
      cells.pose.orientation.w = 1.0;
      std::vector<Point2> local;
      transformPoints(e.pose.inverse(), last_scan_world_, local);
      CorrespondenceParams cp;
      cp.collect_cells = true;
      for (int c : countCorrespondences(*lm, local, cp).matched_cells) {
        const Point2 w = e.pose.transform(lm->cellCenter(c));
        geometry_msgs::Point p;
        p.x = w.x;
        p.y = w.y;
        cells.points.push_back(p);
      }
      if (!cells.points.empty()) markers.markers.push_back(cells);  // rviz flags empty lists
    }
  }
  visualization_msgs::Marker scan;
  scan.header = arr.header;
  scan.ns = "robot_scan";
  scan.type = visualization_msgs::Marker::POINTS;
  scan.scale.x = scan.scale.y = 0.04;
  scan.color.r = 1.0;
  scan.color.a = 0.8;
  scan.pose.orientation.w = 1.0;
  for (const auto& q : last_scan_world_) {
    geometry_msgs::Point p;
    p.x = q.x;
    p.y = q.y;
    scan.points.push_back(p);
  }
  if (!scan.points.empty()) markers.markers.push_back(scan);
  sensors_pub_.publish(arr);
  particles_pub_.publish(particles);
  markers_pub_.publish(markers);
}

void SensorPoseNode::publishTf(const ros::TimerEvent&) {
  const ros::Time now = ros::Time::now();
  const Calibration cal = sharing_->calibration(map_frame_);
  std::vector<geometry_msgs::TransformStamped> dynamic, statics;
  bool resend = false;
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
    if (e.state == SensorState::kConverged || static_sent_[i]) {
      const PoseError d = poseError(e.pose, static_pose_[i]);
      if (!static_sent_[i] || d.xy > 0.005 || d.yaw > deg2rad(0.05)) resend = true;
      static_sent_[i] = true;
      static_pose_[i] = e.pose;
      statics.push_back(t);
    } else {
      dynamic.push_back(t);
    }
  }
  if (!dynamic.empty()) tf_pub_.sendTransform(dynamic);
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

bool SensorPoseNode::onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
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
    res.success = true;
    res.message = "sensor " + std::to_string(req.id) + " re-initialised around its initial guess";
    return true;
  }
  res.success = false;
  res.message = "unknown sensor id " + std::to_string(req.id);
  return true;
}

}  // namespace ispace_mapshare
