#include "ispace_mapshare/ros/robot_step.h"

#include <tf2/exceptions.h>

#include "ispace_mapshare/ros/conversions.h"

namespace ispace_mapshare {

std::string stripLeadingSlash(const std::string& f) {
  return !f.empty() && f[0] == '/' ? f.substr(1) : f;
}

bool lookupPose2(const tf2::BufferCore& tf, const std::string& target, const std::string& source,
                 const ros::Time& stamp, Pose2& out, std::string& err) {
  if (!tf.canTransform(target, source, stamp, &err)) {
    if (err.empty()) err = "no transform " + target + " <- " + source;
    return false;
  }
  try {
    const auto t = tf.lookupTransform(target, source, stamp);
    if (!ros_conv::fromTransformMsg(t.transform, out)) {
      err = "transform " + target + " <- " + source + " has a non-finite or denormalised rotation";
      return false;
    }
    return true;
  } catch (const tf2::TransformException& e) {
    err = e.what();
    return false;
  }
}

PrepareStatus prepareRobotScan(const sensor_msgs::LaserScan& msg, const tf2::BufferCore& tf,
                               const std::string& fixed_frame, const std::string& base_frame,
                               double max_range, RobotScan& out, std::string& why) {
  out.scan = ros_conv::fromROS(msg);
  const ScanError e = validateScan(out.scan);
  if (e != ScanError::kOk) {
    why = std::string("invalid scan: ") + toString(e);
    return PrepareStatus::kInvalidScan;
  }
  const std::string laser = stripLeadingSlash(msg.header.frame_id);
  if (!lookupPose2(tf, fixed_frame, base_frame, msg.header.stamp, out.base_in_fixed, why) ||
      !lookupPose2(tf, base_frame, laser, msg.header.stamp, out.laser_on_base, why))
    return PrepareStatus::kNoTransform;
  out.points_in_base = scanToPoints(out.scan, out.laser_on_base, max_range);
  return PrepareStatus::kOk;
}

RobotStepResult robotStep(const RobotScan& s, SlamEngine* slam,
                          const std::vector<SharedSensor>& term_sensors, MapSharing* sharing,
                          const Pose2& pose_without_slam) {
  RobotStepResult r;
  r.pose = pose_without_slam;
  if (slam) {
    r.slam_ran = slam->processScan(s.scan, s.base_in_fixed, s.laser_on_base,
                                   sensorsInRange(term_sensors, slam->currentPose()));
    r.pose = slam->currentPose();
  }
  if (sharing) r.compared = sharing->onRobotScan(s.scan.stamp, r.pose, s.points_in_base);
  return r;
}

std::string sensorStep(MapSharing& sharing, size_t i, const SensorConfig& config,
                       const sensor_msgs::LaserScan& msg) {
  const std::string frame = stripLeadingSlash(msg.header.frame_id);
  if (frame != config.frame)
    return "scan in frame '" + frame + "', sensor " + std::to_string(config.id) + " is '" +
           config.frame + "'";
  const ScanError e = sharing.addSensorScan(i, ros_conv::fromROS(msg));
  return e == ScanError::kOk ? "" : std::string("invalid scan: ") + toString(e);
}

}  // namespace ispace_mapshare
