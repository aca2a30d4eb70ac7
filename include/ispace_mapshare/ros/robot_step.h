/** \file
 * \brief The one path every robot scan and every fixed-sensor scan takes, in the nodes and in
 * the offline replay alike (as cartographer_ros's offline node calls the live node's handler):
 *
 *   robot scan:  validate -> tf2 (odom -> base_link, base_link -> laser at the stamp)
 *                -> sensors in range for the plugin term -> SLAM update -> comparisons due
 *   sensor scan: frame check -> validate -> local map (rebuilt when due)
 *
 * The SLAM node runs the SLAM half (its sensors come from the companion's SensorEstimateArray),
 * the companion the comparison half (its robot pose is the SLAM node's pose for that very scan),
 * the replay both in one process; the tf2 buffer is the node's listener buffer or, in the
 * replay, a tf2::BufferCore filled from the bag's /tf and /tf_static.
 */
#pragma once

#include <sensor_msgs/LaserScan.h>
#include <tf2/buffer_core.h>

#include <string>
#include <vector>

#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/slam/slam_engine.h"

namespace ispace_mapshare {

/** \brief A robot scan made ready for the core. */
struct RobotScan {
  LaserScan2D scan;
  Pose2 base_in_fixed;  ///< base_link in the fixed frame (odom for SLAM) at the stamp
  Pose2 laser_on_base;  ///< the laser on base_link at the stamp
  std::vector<Point2> points_in_base;  ///< valid returns up to the robot range, in base_link
};

/** \brief Why a scan could not be prepared. */
enum class PrepareStatus {
  kOk,
  kInvalidScan,  ///< validateScan() said no (the reason is in \a why)
  kNoTransform,  ///< a transform is missing at the stamp (maybe not yet: see the replay)
};

/** \brief Validates and converts \a msg and looks up base_link in \a fixed_frame and the laser on
 * base_link at its stamp, without waiting. \a why names the reason on failure. */
PrepareStatus prepareRobotScan(const sensor_msgs::LaserScan& msg, const tf2::BufferCore& tf,
                               const std::string& fixed_frame, const std::string& base_frame,
                               double max_range, RobotScan& out, std::string& why);

/** \brief target <- source at \a stamp from any tf2 buffer, without waiting; false with \a err. */
bool lookupPose2(const tf2::BufferCore& tf, const std::string& target, const std::string& source,
                 const ros::Time& stamp, Pose2& out, std::string& err);

/** \brief What one robot step did. */
struct RobotStepResult {
  bool slam_ran = false;        ///< the RBPF ran (the robot moved enough)
  Pose2 pose;                   ///< base_link in the map after the step
  std::vector<size_t> compared;  ///< sensors compared with this scan
};

/** \brief One robot scan through the system. With \a slam: the sensors of \a term_sensors in
 * range (sensorsInRange) go into the plugin term, the RBPF steps and its pose is used; without,
 * \a pose_without_slam is the robot's map pose (the companion). With \a sharing, the comparisons
 * that are due run at that pose. */
RobotStepResult robotStep(const RobotScan& scan, SlamEngine* slam,
                          const std::vector<SharedSensor>& term_sensors, MapSharing* sharing,
                          const Pose2& pose_without_slam = Pose2{});

/** \brief One fixed-sensor scan: a scan not in the sensor's configured frame is refused (a wrong
 * frame means a wrong pose), then MapSharing::addSensorScan(). Returns "" or the reason it was
 * dropped. */
std::string sensorStep(MapSharing& sharing, size_t sensor_index, const SensorConfig& config,
                       const sensor_msgs::LaserScan& msg);

/** \brief A frame id without its leading '/' (tf2 frame ids have none; old bags do). */
std::string stripLeadingSlash(const std::string& frame);

}  // namespace ispace_mapshare
