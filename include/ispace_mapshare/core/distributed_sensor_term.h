/** \file
 * \brief The paper's Fig. 5(2) term for one robot particle: its scan, moved into each in-range
 * sensor's frame through the sensor's current best pose, compared with the sensor's local map
 * by the slope comparison and the matched-cell count. ROS-free and MRPT-free; the MRPT plugin
 * map type only forwards to it.
 */
#pragma once

#include <Eigen/Core>
#include <vector>

#include "ispace_mapshare/core/comparison.h"
#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

/** \brief One fixed sensor as the robot's particle filter sees it. */
struct SharedSensor {
  int id = 0;
  Pose2 pose;  ///< best sensor pose in the map frame (paper: highest-likelihood particle)
  double confidence = 0.0;  ///< in [0, 1]: scales the term (0 = the sensor does not pull)
  LocalMap::ConstPtr map;   ///< immutable, shared by every particle
  bool slope_term = true;   ///< false: matched cells only (the paper's "conventional matching")
  double range = 5.0;       ///< monitoring range (m): the robot must be this close to the pose
};

/** \brief The sensors of \a all that take part in the term for a robot at \a robot_pose:
 * within their monitoring range of the robot, with a local map and a confidence > 0. The SLAM
 * node and the replay both select with it. */
std::vector<SharedSensor> sensorsInRange(const std::vector<SharedSensor>& all,
                                         const Pose2& robot_pose);

struct DistributedSensorTermParams {
  /** The comparison (as in the sensor filters, sharper slope by default); a sensor whose
   * slope_term is false is compared with count_only set. */
  ComparisonParams comparison = defaultComparison();
  /** Weight of a structure-distance term (0 = the paper's terms only): the mean over points of
   * -0.5 (d / field_sigma)^2, d the point-to-structure distance capped at field_max_distance.
   * Sharper than the matched-cell count at 100 mm cells, in yaw especially. Proposed mode only. */
  double field_weight = 0.0;
  double field_sigma = 0.05;
  double field_max_distance = 0.3;
  int decimation = 2;  ///< use every n-th scan point (cost vs accuracy)

  static ComparisonParams defaultComparison() {
    ComparisonParams c;
    c.slope_sigma = deg2rad(2.0);
    return c;
  }
};

/** \brief The log-likelihood added to a robot particle at \a robot_pose (map frame), from its
 * scan \a scan_in_base (points in base_link). 0 when no sensor has confidence. */
double distributedSensorLogLikelihood(const std::vector<SharedSensor>& sensors,
                                      const std::vector<Point2>& scan_in_base,
                                      const Pose2& robot_pose,
                                      const DistributedSensorTermParams& p = {});

/** \brief Confidence of a sensor estimate from its covariance: sigma_ref^2 / (sigma_ref^2 +
 * sigma_xy^2 + (lever * sigma_yaw)^2), 0 for an unseen sensor. A sensor still a metre off thus
 * barely pulls the robot's particles (the circularity pitfall), a converged one pulls fully. */
double sensorConfidence(const Eigen::Matrix3d& cov, bool seen, double sigma_ref = 0.05,
                        double lever = 3.0);

}  // namespace ispace_mapshare
