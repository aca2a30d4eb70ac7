/** \file
 * \brief Trajectories and ground truth on disk: TUM files, the simulator's ground_truth.yaml.
 */
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

using TimedPose = std::pair<double, Pose2>;

/** \brief ground_truth.yaml: {sensors: [{id, pose: {x, y, yaw_deg}}]}. */
std::map<int, Pose2> loadGroundTruthSensors(const std::string& path,
                                            std::map<int, double>* clock_offsets = nullptr);
/** \brief TUM trajectory "t x y z qx qy qz qw" (comments with #). Throws ConfigError naming the
 * line. */
std::vector<TimedPose> loadTum(const std::string& path);
std::string toTum(const std::vector<TimedPose>& traj);

}  // namespace ispace_mapshare
