/** \file
 * \brief The joint refinement applied to a MapSharing run: keyframes recorded during the run,
 * the sensors as the filters left them, the results written back (poses, covariances,
 * unobservable states) and the trajectory corrected. Used by mapshare_replay at the end and by
 * the companion node's ~refine service.
 */
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/refine/joint_refinement.h"

namespace ispace_mapshare {

/** \brief The robot keyframes of a run: one per RBPF step. */
class KeyframeRecorder {
 public:
  /** \brief A robot scan that made an RBPF step: its stamp, odometry and points in base_link. */
  void add(double stamp, const Pose2& odom, const std::vector<Point2>& scan_in_base);
  const std::vector<RefineKeyframe>& keyframes() const { return kfs_; }
  size_t size() const { return kfs_.size(); }

 private:
  std::vector<RefineKeyframe> kfs_;
};

struct SharingRefinement {
  bool ran = false;
  std::string skipped;                ///< why it did not run (ran false)
  std::vector<size_t> sensor_index;   ///< MapSharing index of each refined sensor
  JointRefineResult result;           ///< with the sensors' residuals
  bool has_without = false;
  JointRefineResult without_sensors;  ///< the same problem without them (claim B), if asked
  std::vector<double> kf_stamps;
  std::vector<Pose2> kf_before;
  std::vector<std::pair<double, Pose2>> trajectory;  ///< corrected (base_link in the map)
  std::vector<std::pair<double, Pose2>> trajectory_without;  ///< ... by the run without sensors
};

/** \brief Refines the run: initial keyframe poses from \a traj (matched by stamp), every sensor
 * with a local map and accepted comparisons at its current estimate; applies the result to
 * \a sharing (MapSharing::applyRefinement) unless it failed. \a also_without_sensors solves
 * the problem a second time without the sensors' residuals (for the report's claim B). */
SharingRefinement refineSharing(MapSharing& sharing, const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<std::pair<double, Pose2>>& traj,
                                const JointRefineParams& p, bool also_without_sensors);

}  // namespace ispace_mapshare
