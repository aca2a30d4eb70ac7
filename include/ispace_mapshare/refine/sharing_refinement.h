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

#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/refine/global_search.h"
#include "ispace_mapshare/refine/joint_refinement.h"
#include "ispace_mapshare/refine/robot_target.h"
#include "ispace_mapshare/refine/scan_localisation.h"

namespace ispace_mapshare {

/** \brief The robot keyframes of a run: one per RBPF step. */
class KeyframeRecorder {
 public:
  /** \brief A robot scan that made an RBPF step: its stamp, odometry and points in base_link;
   * \a travelled / \a turned: the robot's travel since the previous keyframe when scans that
   * qualified were left out in between (RefineKeyframe::travelled), else 0. */
  void add(double stamp, const Pose2& odom, const std::vector<Point2>& scan_in_base,
           double travelled = 0.0, double turned = 0.0);
  const std::vector<RefineKeyframe>& keyframes() const { return kfs_; }
  size_t size() const { return kfs_.size(); }

 private:
  std::vector<RefineKeyframe> kfs_;
};

struct SharingRefinement {
  bool ran = false;
  std::string skipped;               ///< why it did not run (ran false)
  std::vector<size_t> sensor_index;  ///< MapSharing index of each refined sensor
  /** Per refined sensor (same order): its fit to the robot's detections (ok false: none used;
   * a sensor without accepted comparisons is refined only when this fit is ok). */
  std::vector<RobotTargetFit> robot_fits;
  JointRefineResult result;          ///< with the sensors' residuals
  /** The robot map's spread (mapSpread) at the SLAM's keyframe poses, at the loop search's
   * graph's (spread_loops, 0 when it closed no loop the path missed) and at the refined ones;
   * path_rejected: the refined path spread it more than either other (max_spread_increase), so
   * result holds the sensors fitted to the graph's path (path_from_loops: it spread the map no
   * more than the SLAM's) or else the SLAM's, and the trajectory is that path (spread_after is
   * still the rejected path's). */
  double spread_before = 0.0, spread_after = 0.0, spread_loops = 0.0;
  bool path_rejected = false;
  bool path_from_loops = false;
  /** With joint_rounds > 0 and the refined path kept: the rounds with the sensors moving the
   * path ran (result is theirs unless joint_rejected: they spread the map, spread_joint, more
   * than max_spread_increase over spread_after; result is then the sensors fitted to the
   * path). Their time is in result.seconds. */
  bool joint_ran = false, joint_rejected = false;
  double spread_joint = 0.0;
  /** The same rounds without the sensors' residuals, from the same path (claim B), if asked
   * and the rounds ran; its time is not in result.seconds. */
  bool has_without = false;
  JointRefineResult without_sensors;
  std::vector<double> kf_stamps;
  std::vector<Pose2> kf_before;
  std::vector<std::pair<double, Pose2>> trajectory;          ///< corrected (base_link in the map)
  std::vector<std::pair<double, Pose2>> trajectory_without;  ///< ... by the run without sensors
  ScanLocalisationCounts localised;  ///< the poses between the keyframes (localiseScans)
  /** Wall time of the steps (s): the path alone (with its loop search and map spreads), the
   * sensors' fits to the robot's detections, the sensors against the path (with the joint
   * rounds), the poses between the keyframes; report_only: what ran only for the report
   * (also_without_sensors: the rounds and the poses without the sensors). */
  struct Times {
    double path = 0.0, robot_fits = 0.0, sensors = 0.0, localise = 0.0, report_only = 0.0;
  } times;
};

/** \brief \a s (a sensor placed in the map of the keyframes at \a before) moved with the
 * path's correction around it: each keyframe within \a range of it moves it rigidly with itself
 * (from before[k] to after[k]) and the mean of those poses is returned; the nearest keyframe's
 * when none is that close, \a s itself when there are no keyframes. refineSharing starts each
 * sensor there when it keeps a path other than the SLAM's (and, more than 0.05 m or 1 deg away,
 * from the sensor's own pose too, keeping the fit with the most correspondences net of
 * conflicts): a filter's pose is right in the map it was matched in, and the refined path can be
 * decimetres from that map (measured, a 100-sensor random building, seed 2: 10 sensors the
 * SLAM's map put 0.33-0.63 m off, and 0.002-0.06 m off in the map around it, had been fitted
 * from there to poses 0.1-0.6 m off in the refined map around them; now 1 of 100 is, 0.16 m). */
Pose2 carriedWithPath(const Pose2& s, double range, const std::vector<Pose2>& before,
                      const std::vector<Pose2>& after);

/** \brief Refines the run: initial keyframe poses from \a traj (matched by stamp), refined alone
 * first (the path); then every sensor with a local map and accepted comparisons at its current
 * estimate (carriedWithPath), and every sensor whose robot candidates fit the robot's trajectory
 * (fitSensorToRobot against \a traj corrected by that path: the fit's
 * pose is the initial value when the filter's does not explain the detections, and the
 * detections are residuals with the sensor's clock offset); applies the result to
 * \a sharing (MapSharing::applyRefinement) unless it failed. With joint_rounds > 0, then the
 * rounds where the sensors move the path too (SharingRefinement::joint_ran);
 * \a also_without_sensors solves those rounds a second time without the sensors' residuals
 * (for the report's claim B). With \a scans (every robot scan, stamps ascending) and
 * JointRefineParams::localise_scans, the trajectories' poses between the keyframes are each
 * matched against them (localiseScans); else moved rigidly with them (correctTrajectory). */
SharingRefinement refineSharing(MapSharing& sharing, const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<std::pair<double, Pose2>>& traj,
                                const JointRefineParams& p, bool also_without_sensors,
                                const std::vector<TimedScan>* scans = nullptr);

/** \brief Each refined, consistent sensor of \a fits (refineJointly's for \a sensors against
 * \a kfs held fixed) whose std-dev along its weakest direction is 3 or more times the one across
 * it, fitted again from p.restart_shift either side along that direction, and, where the count
 * of correspondences net of conflicts (SensorMatchCounter) every centimetre along it within
 * p.restart_shift peaks more than 2 % above the fit's, from that peak at the finest gate alone,
 * on p.threads; the fit with the most correspondences net of conflicts kept (a peak's only if
 * more than 2 % above the others), its covariance widened along that direction to half the
 * spread of the fits within 2 % of it (and `observable` false when that is more than
 * p.unobservable_std_xy). See JointRefineParams::restart_shift; refineSharing calls
 * it after fitting the sensors to the path. */
void restartAlongWeakest(const std::vector<RefineKeyframe>& kfs,
                         const std::vector<RefineSensor>& sensors, const JointRefineParams& p,
                         const KeyframeTargets& targets, std::vector<RefinedSensor>& fits);

/** \brief What the global search did for one sensor. */
struct Relocation {
  size_t index = 0;  ///< MapSharing index
  int id = 0;
  std::string why;  ///< "inconsistent" or "no initial guess"
  GlobalSearchResult search;
  Pose2 before, after;
  SensorState state = SensorState::kInconsistent;
  double conflict_ratio = 0.0;  ///< of the pose kept
  /** The robot as negative evidence at the pose kept: scans in which the trajectory puts the
   * robot in its line of sight, and the fraction with a detection (0 / 0: not checked). */
  size_t robot_in_view = 0;
  double robot_coverage = 0.0;
  double seconds = 0.0;         ///< the search and the fits of its modes
  double search_seconds = 0.0;  ///< the search alone
  double map_width_m = 0.0, map_height_m = 0.0, map_resolution = 0.0;  ///< what was searched
  /** The search's modes (best first) refined against the path: the evidence the pose kept was
   * chosen on. */
  struct Mode {
    Pose2 pose;          ///< refined from the mode
    double score = 0.0;  ///< the search's score of the mode
    bool refined = false, consistent = false;
    size_t residuals = 0, conflicts = 0;
    bool fits() const { return refined && consistent; }  ///< a pose the relocation may keep
  };
  std::vector<Mode> modes;
};

struct RelocationParams {
  GlobalSearchParams search;
  /** The second mode within this fraction of the first one's score: ambiguous. */
  double ambiguity_margin = 0.05;
};

/** \brief Of the search's modes refined against the path (best-scoring first), the one a
 * relocation keeps: the first that was refined and is consistent; -1 when none is. Not the one
 * with the most correspondences: their count follows the robot's traffic through the view as
 * much as the fit (measured, freiburg-101 with fixed sensors and no guess: a mode 13 m off, 2042
 * residuals and no conflict, had been kept as converged over the true one's 1625, scoring 0.785
 * against 0.855). */
int keptMode(const std::vector<Relocation::Mode>& modes);

/** \brief The global search (no guess) for every sensor that the refinement found
 * inconsistent, or that was configured without an initial pose: its static local map against
 * \a map (the refined global map); the best two modes are each refined against the refined
 * path (held fixed) and the first consistent one (the best-scoring) is kept; state
 * converged, unobservable, ambiguous (both modes consistent and scoring within the margin) or
 * inconsistent (neither fits, or the robot drove through the kept pose's view unseen:
 * RobotDetectionParams::min_unseen_scans). Sensors the refinement placed by their detections of
 * the robot are not searched. Applied to \a sharing. */
std::vector<Relocation> relocateSensors(MapSharing& sharing, const SharingRefinement& ref,
                                        const std::vector<RefineKeyframe>& keyframes,
                                        const GridMap& map, const JointRefineParams& p,
                                        const RelocationParams& rp = {});

}  // namespace ispace_mapshare
