/** \file
 * \brief Errors against ground truth, timing statistics and the replay's report files
 * (report.json, report.md, PNG figures drawn with OpenCV).
 */
#pragma once

#include <map>
#include <string>
#include <vector>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/io/trajectory_io.h"

namespace ispace_mapshare {

/** \brief RMSE of position over poses of \a est whose stamp has a ground truth within \a tol s. */
struct TrajectoryError {
  double ate_rmse = 0.0;
  double final_xy = 0.0;  ///< position error at the last matched pose (loop-closure error)
  double final_yaw = 0.0;
  double max_xy = 0.0;
  /** After the SE(2) transform that fits the path onto the truth (the gauge removed: the map
   * frame is the robot's first pose, and a tenth of a degree there turns the whole map). */
  double ate_aligned = 0.0;
  size_t matched = 0;
};
TrajectoryError trajectoryError(const std::vector<TimedPose>& est,
                                const std::vector<TimedPose>& truth, double tol = 0.02);

/** \brief Percentiles of a sample (copy-sorted); p in [0, 100]. */
double percentile(std::vector<double> v, double p);

/** \brief A sensor's error in the robot's map around it: the estimated trajectory's poses within
 * \a radius of the sensor's true position, fitted (SE(2)) onto their truth at the same stamps;
 * that fit applied to the estimate \a est, compared with \a truth. What the calibration is worth
 * where it is used (the robot's map there) when the map as a whole is bent; with an infinite
 * \a radius, the sensor's error after the whole path's alignment. False (nothing set)
 * with fewer than 5 such poses or all of them within 0.5 m of each other. */
bool localSensorError(const Pose2& est, const Pose2& truth, const std::vector<TimedPose>& traj,
                      const std::vector<TimedPose>& truth_traj, double radius, PoseError& out);

struct ReplayTiming {
  double wall_s = 0.0, bag_s = 0.0;
  std::vector<double> scan_ms;
  /** The live robot fits (refine/live_robot_fit.h): wall time (in scan_ms too), fits, seeds. */
  double live_fit_s = 0.0;
  size_t live_fits = 0, live_seeds = 0;
  /** The live global searches (refine/live_global_search.h): wall time (in scan_ms too),
   * searches, seeds. */
  double live_search_s = 0.0;
  size_t live_searches = 0, live_search_seeds = 0;
};

/** \brief What the final joint refinement did (filled by the replay from SharingRefinement). */
struct RefinementSummary {
  bool ran = false;
  std::string skipped;  ///< why not, when it did not run
  double seconds = 0.0;  ///< the joint solves and the global searches (relocated)
  /** The whole end-of-run phase, wall time: the robot fits of every sensor, the solves, the
   * refined map's rendering and the global searches (what the replay waits for after the bag),
   * but for the comparison without the sensors (without_seconds: run for the report only, with
   * a ground-truth trajectory). */
  double phase_seconds = 0.0;
  double without_seconds = 0.0;
  /** The phase's steps (s, wall): the robot's path alone (its loop search included), the
   * sensors' fits to the robot's detections, the sensors' solve (and joint rounds), the poses
   * between the keyframes, the refined map, the global searches. */
  double path_s = 0.0, robot_fits_s = 0.0, sensors_s = 0.0, localise_s = 0.0, map_s = 0.0,
         searches_s = 0.0;
  /** SharingRefinement's joint rounds (joint_rounds > 0): ran; rejected for the map spread
   * (spread_joint) they gave. */
  bool joint_ran = false, joint_rejected = false;
  double spread_joint = 0.0;
  size_t keyframes = 0, scan_pairs = 0, loop_pairs = 0, rejected_pairs = 0;
  size_t held_closures = 0;  ///< of the rejected, the loop search's closures held by their match
  /** The loop search before it: pairs searched, matches accepted, kept by the pose graph, of
   * them loops the SLAM's path missed. */
  size_t loop_searched = 0, loop_matches = 0, loop_closures = 0, loop_missed = 0;
  double loop_seconds = 0.0;
  int loop_searches = 0;  ///< searches whose matches its graph solved
  /** SharingRefinement's map spread: the SLAM's path, the refined one, the loop search's graph
   * (0: it closed no loop the path missed). */
  double spread_before = 0.0, spread_after = 0.0, spread_loops = 0.0;
  /** The odometry's systematic errors estimated with the refined path (JointRefineResult's
   * OdometryCalibration): reading = truth x (1 + scale error), heading drift per metre, rotation
   * scale error; with their std-devs. */
  bool odom_estimated = false;
  double odom_scale_error = 0.0, odom_drift = 0.0, odom_rotation_scale_error = 0.0;
  double odom_scale_error_std = 0.0, odom_drift_std = 0.0, odom_rotation_scale_error_std = 0.0;
  bool path_rejected = false;
  bool path_from_loops = false;  ///< rejected, the loop search's graph's path kept instead
  /** The trajectory's poses between the keyframes (localiseScans): with a scan, matched. */
  size_t scans_between = 0, scans_localised = 0;
  double localise_seconds = 0.0;
  TrajectoryError slam_before;  ///< the RBPF's trajectory (ReplayReport::slam is the refined one)
  bool has_without = false;
  TrajectoryError slam_without;  ///< refined without the sensors' residuals (claim B)
  struct Sensor {
    int id = 0;
    Pose2 before, after;
    bool refined = false, observable = true;
    size_t residuals = 0, keyframes = 0, conflicts = 0;
    bool consistent = true;
    double rms = 0.0, weak_std_xy = 0.0, weak_direction = 0.0, yaw_std = 0.0;
    /** The robot as a target (refine/robot_target.h): candidates paired with the trajectory,
     * detections that fit the footprint, those used by the refinement, the clock offset. */
    size_t robot_candidates = 0, robot_detections = 0, robot_detections_used = 0;
    bool robot_fit = false, robot_from_search = false;
    std::string robot_message;  ///< why there is no fit
    double clock_offset = 0.0, clock_offset_std = 0.0, robot_rms = 0.0, robot_coverage = 0.0;
    bool clock_observable = true;  ///< false: held at 0 (a straight pass at constant speed)
  };
  std::vector<Sensor> sensors;
  /** The global search (sensors inconsistent after the refinement, or without a guess). */
  struct Relocated {
    int id = 0;
    std::string why, state;
    double best_score = 0.0, second_score = 0.0, seconds = 0.0, conflict_ratio = 0.0;
    double search_seconds = 0.0;  ///< the search alone (seconds: with the fits of its modes)
    double map_width_m = 0.0, map_height_m = 0.0, map_resolution = 0.0;  ///< the map searched
    size_t evaluated = 0;         ///< bound and score evaluations
    size_t robot_in_view = 0;    ///< scans with the robot in the kept pose's view (0: no check)
    double robot_coverage = 0.0;  ///< ... of which with a detection
    Pose2 before, after;
    /** The search's modes refined (Relocation::Mode's fields): pose, score, residuals,
     * conflicts; consistent is Relocation::Mode::fits() (refined and consistent: a pose the
     * relocation may keep), report.json's relocated[].modes[].consistent. */
    struct Mode {
      Pose2 pose;
      double score = 0.0;
      bool consistent = false;
      size_t residuals = 0, conflicts = 0;
    };
    std::vector<Mode> modes;
  };
  std::vector<Relocated> relocated;
};

struct ReplayReport {
  std::string mode;
  std::string profile;  ///< mapshare_replay --profile (empty: options set directly)
  uint64_t seed = 0;
  std::string bag;
  Calibration calibration;
  /** The calibration at the end of the bag, before the final fit and refinement: what the
   * filters (and the live robot fits) gave while mapping. May be empty. */
  Calibration mapping_calibration;
  std::vector<SensorStatus> sensors;
  std::map<int, Pose2> truth;  ///< may be empty
  std::map<int, double> truth_clock_offset;  ///< simulated sensors' clock offsets (s), if given
  /** Each sensor's localSensorError() (with a ground-truth trajectory), by id: within its
   * monitoring range (local_error) and over the whole path (aligned_error: the gauge removed, as
   * the aligned ATE). */
  std::map<int, PoseError> local_error, aligned_error;
  /** mapping_calibration's error in the SLAM's map around each sensor (the RBPF's path within
   * the monitoring range fitted onto the truth), by id. */
  std::map<int, PoseError> mapping_local_error;
  bool has_truth_trajectory = false;
  TrajectoryError slam;
  ReplayTiming timing;
  int particles = 0;
  int keyframes = 0;
  /** Improved proposal: proposals fitted / particles that needed one (resampled copies share). */
  size_t proposals_fitted = 0, proposals_needed = 0;
  /** [ImprovedProposal] track_scans: scans checked for a slip / of them corrected. */
  size_t slips_checked = 0, slips_corrected = 0;
  bool interrupted = false;  ///< the run was stopped (SIGINT / SIGTERM) before the bag's end
  std::string read_error;    ///< the bag could not be read to its end (why); empty = it was
  RefinementSummary refinement;
};

std::string reportJson(const ReplayReport& r);

/** \brief Draws the global map with initial / actual / estimated sensor poses, monitoring
 * ranges and the robot trajectory (and ground truth). */
void drawMapFigure(const std::string& png, const GridMap& map, const ReplayReport& r,
                   const std::vector<TimedPose>& traj, const std::vector<TimedPose>& truth);
/** \brief Per sensor: matched cells and slope difference over the comparisons (Fig. 11-14). */
void drawComparisonsFigure(const std::string& png, const ReplayReport& r);
/** \brief One sensor's local map with the robot scan of its best comparison: matched cells in
 * blue, scan points in red, representative points (the paper's Fig. 6/7 view). */
void drawSensorFigure(const std::string& png, const LocalMap& map,
                      const std::vector<Point2>& scan_in_sensor);

/** \brief report.md: tables, figure links. */
std::string reportMarkdown(const ReplayReport& r, const std::vector<std::string>& figures);

}  // namespace ispace_mapshare
