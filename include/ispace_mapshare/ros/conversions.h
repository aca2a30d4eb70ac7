/** \file
 * \brief Conversions between the ROS-free core types and ROS messages.
 */
#pragma once

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Transform.h>
#include <nav_msgs/OccupancyGrid.h>
#include <ros/time.h>
#include <sensor_msgs/LaserScan.h>

#include <Eigen/Core>
#include <boost/array.hpp>
#include <string>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/LocalMapData.h"
#include "ispace_mapshare/SensorEstimate.h"
#include "ispace_mapshare/core/distributed_sensor_term.h"
#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {
namespace ros_conv {

/** \brief Time base of simulated bags: t = 0 of a scenario is this ROS time (ROS time 0 means
 * "latest" to tf, so simulated data never uses it). */
constexpr double kSimTimeBase = 1.7e9;

inline ros::Time toRosTime(double t) { return ros::Time(t); }
inline double toSec(const ros::Time& t) { return t.toSec(); }

sensor_msgs::LaserScan toROS(const LaserScan2D& s, const std::string& frame,
                             const ros::Time& stamp);
LaserScan2D fromROS(const sensor_msgs::LaserScan& m);

geometry_msgs::Pose toPoseMsg(const Pose2& p);
geometry_msgs::Transform toTransformMsg(const Pose2& p);
/** \brief Planar part of a 3D pose (yaw from the quaternion; roll/pitch ignored). Returns false
 * for a non-finite or denormalised quaternion. */
bool fromPoseMsg(const geometry_msgs::Pose& m, Pose2& out);
bool fromTransformMsg(const geometry_msgs::Transform& m, Pose2& out);

/** \brief Planar covariance (x, y, yaw) into / out of a ROS 6x6 row-major covariance. */
void toCovariance6(const Eigen::Matrix3d& c, boost::array<double, 36>& out);
Eigen::Matrix3d fromCovariance6(const boost::array<double, 36>& in);

/** \brief A local map as an OccupancyGrid in the sensor frame: 0..100 probabilities, -1 for
 * never observed (map_server's "trinary" is applied by the global map publisher instead). */
nav_msgs::OccupancyGrid toOccupancyGrid(const LocalMap& m, const std::string& frame,
                                        const ros::Time& stamp);
/** \brief A global map (e.g. the SLAM node's /map) as a GridMap: 0..100 -> 0..1, -1 unknown.
 * Throws std::invalid_argument on a rotated origin or a wrong data size. */
GridMap toGridMap(const nav_msgs::OccupancyGrid& g);
/** \brief Rebuilds a local map from an OccupancyGrid (static cells at cell centres; any cell
 * with occupancy > 0 counts as hit, so pass the thresholds the sensor unit used). Throws
 * std::invalid_argument for a rotated origin, a zero resolution or a size mismatch. */
LocalMap::ConstPtr fromOccupancyGrid(const nav_msgs::OccupancyGrid& g,
                                     const LocalMapFeatureParams& p = {});

/** \brief A local map with its cells, hit counts, centroids and feature parameters: what
 * fromLocalMapMsg() needs to rebuild exactly the same map (same features, same comparisons). */
ispace_mapshare::LocalMapData toLocalMapMsg(const LocalMap& m, const std::string& frame,
                                        const ros::Time& stamp, uint32_t scans);
/** \brief Throws std::invalid_argument naming the field when a size disagrees or the geometry
 * is unusable. */
LocalMap::ConstPtr fromLocalMapMsg(const ispace_mapshare::LocalMapData& msg);

/** \brief The term inputs of a SensorEstimate (term_pose, term_confidence, term_slope,
 * monitoring_range) with \a map; false when the pose is not finite. */
bool termSensorFromMsg(const ispace_mapshare::SensorEstimate& m, LocalMap::ConstPtr map,
                       SharedSensor& out);
/** \brief Fills those fields of \a m from \a s (a sensor absent from the term: confidence 0). */
void termSensorToMsg(const SharedSensor* s, double monitoring_range,
                     ispace_mapshare::SensorEstimate& m);

}  // namespace ros_conv
}  // namespace ispace_mapshare
