/** \file
 * \brief The final joint refinement: the robot's keyframe poses and every visited fixed sensor's
 * pose in one robust least-squares problem (Ceres), after the particle filters gave the initial
 * values and the data association.
 *
 * Residuals, each divided by its standard deviation:
 *  - odometry between consecutive keyframes (the motion model's noise, as in MRPT's ini),
 *    corrected by the odometry's systematic errors, estimated with the path (OdometryCalibration:
 *    a wheel radius off by 1 % makes every metre 1 cm long, unequal wheels turn the heading by
 *    the same amount every metre; the motion model treats both as zero-mean noise);
 *  - robot scan <-> robot scan, point-to-line, between keyframes that overlap, incl. loop
 *    closures (a non-consecutive pair is kept only while enough of its points correspond);
 *  - robot scan <-> fixed sensor's static local map, point-to-line against the sub-cell
 *    centroids and normals of the static cells (point-to-point where a cell has no normal), for
 *    every keyframe inside the sensor's monitoring area.
 * Correspondences are found again in a few rounds with a shrinking gate (ICP-style); each round
 * is one Ceres solve with a Cauchy loss. Gauge: the first keyframe is held fixed.
 *
 * Observability: per sensor, the information of its own residuals about its pose (3x3, at the
 * solution, robust weights included). A sensor whose weakest direction is known worse than
 * `unobservable_std_xy` (or its yaw worse than `unobservable_std_yaw`) is reported unobservable,
 * with that direction: e.g. a sensor that sees two parallel walls only.
 */
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"
#include "ispace_mapshare/core/robot_detection.h"
#include "ispace_mapshare/refine/loop_closure.h"

namespace ispace_mapshare {

/** \brief One robot keyframe: where the RBPF put it, the odometry there, its scan. */
struct RefineKeyframe {
  double stamp = 0.0;
  Pose2 pose;                ///< initial value, map frame
  Pose2 odom;                ///< odom -> base_link at the stamp
  std::vector<Point2> scan;  ///< robot scan in base_link, in beam order
  /** Robot travel (m, rad) since the previous keyframe when keyframes were left out in between
   * (revisits thinned by the companion node); 0 = none left out. The odometry factor's noise
   * grows with it instead of the straight-line odometry delta. */
  double travelled = 0.0;
  double turned = 0.0;
};

/** \brief One fixed sensor to refine. */
struct RefineSensor {
  int id = 0;
  Pose2 pose;  ///< initial value (the filters' final estimate), map frame
  LocalMap::ConstPtr map;
  double range = 5.0;  ///< monitoring range (m): keyframes within it are compared
  /** The robot's body seen by this sensor (refine/robot_target.h): returns in the sensor frame,
   * the robot at the detection's stamp - clock_offset as keyframe (+) delta, and its velocity
   * (robot frame) there. Residual: each return's distance to the footprint's outline. */
  struct Detection {
    size_t keyframe = 0;
    Pose2 delta, velocity;
    std::vector<Point2> points;
  };
  std::vector<Detection> detections;
  /** The sensor's clock minus the robot's (s), as in RobotTargetFit; refined too, with a prior
   * of this std-dev around the given value (the pose's covariance has the offset marginalised),
   * or held (clock_fixed). */
  double clock_offset = 0.0;
  double clock_offset_std = 0.05;
  /** The clock held at clock_offset (RobotTargetFit::clock_observable false): the pose's
   * covariance gains (clock_offset_std x clock_velocity)^2 along clock_velocity, the shift an
   * offset of that std-dev would be. */
  bool clock_fixed = false;
  Point2 clock_velocity{0.0, 0.0};  ///< the robot's over the detections (map frame, m/s)
};

struct JointRefineParams {
  bool use_sensors = true;  ///< false: the same problem without the sensors' residuals
  bool refine_path = true;  ///< false: the keyframes are held where they are given (sensors only)
  /** With refine_path false: the scan pairs counted at the end all the same (scan_pairs,
   * loop_pairs, ...). Off for a caller that has them from the refinement of the same path. */
  bool count_pairs = true;
  /** Odometry noise (MRPT's Thrun motion model, [MotionModel] a1..a4 and floors). */
  double odom_a1 = 0.05, odom_a2 = 0.001, odom_a3 = 0.05, odom_a4 = 0.05;
  double odom_min_std_xy = 0.01, odom_min_std_yaw = deg2rad(0.5);
  /** The odometry between two keyframes costs quadratically up to this whitened norm (its
   * (x, y, yaw) residual over the motion model's std-devs) and linearly beyond (Huber; 0:
   * quadratic everywhere). A stretch where the wheels are simply wrong then yields to the scans
   * instead of being split with them. Measured (freiburg-079, whose wheels count a reversal
   * forwards for 25 scans, 6 fixed sensors, seed 1): quadratic, the refined path bent 5 m there
   * (ATE 0.566 m, map spread 0.123); 3, 5 and 10: ATE 0.112, 0.112, 0.114 m. At 3 (3 % of
   * right odometry factors beyond it, a chi-square of 3 degrees) a random building of the
   * hard views (seed 13) had 0.6 s of its path 0.43 m off (ATE 0.005 -> 0.024 m); at 5 (a
   * right factor in 65000, were the motion model's std-devs exact) not. */
  double odom_huber = 5.0;
  /** Estimate the odometry's systematic errors (OdometryCalibration) with the path, each with a
   * zero-mean prior of the std-dev below (0: held at zero); only on a path of at least
   * `odom_calibration_min_path` metres (shorter, they are held at zero: the plain motion
   * model). */
  bool odom_calibration = true;
  /** ... of the translation scale error (fraction). The paper profile holds it (0): with its
   * 5 m robot range the scans see few corridor ends, and estimating it shrank the refined path
   * along the corridors (config/paper.ini). */
  double odom_scale_std = 0.05;
  double odom_drift_std = deg2rad(2.0);      ///< of the heading drift (rad per metre)
  double odom_rotation_scale_std = 0.05;     ///< of the rotation scale error (fraction)
  double odom_calibration_min_path = 10.0;   ///< (m)
  int points_per_scan = 90;          ///< robot scan points matched with other keyframes
  int sensor_points_per_scan = 360;  ///< ... with a sensor's local map (evenly by beam)
  double point_sigma = 0.03;         ///< std-dev of one point-to-line residual (m)
  /** ... of a robot point against a sensor's local map (0 = point_sigma). */
  double sensor_point_sigma = 0.0;
  double normal_radius = 0.15;  ///< neighbourhood (m) of a scan point's line fit
  double max_line_rms = 0.02;   ///< a neighbourhood with more scatter is not a line (m)
  /** Corresponding points whose surfaces' normals differ more than this are not paired (the
   * two sides of a corner, a surface one keyframe does not see). */
  double max_normal_angle = deg2rad(30.0);
  double pair_distance = 3.0;     ///< keyframes this close (m) are matched with each other
  /** Previous keyframes each is matched with, at offsets 1, 2, 4, 8, ...: beyond the
   * neighbours, the longer links keep the errors of a corridor's few features along it from
   * adding up pair by pair (measured, 2 -> 4: the paper scenario's runs with every sensor within
   * 0.02 m / 0.3 deg 94 -> 100 %, random buildings' ATE max 0.018 -> 0.010 m). */
  int sequential_pairs = 4;
  /** ... the longer links only over a stretch that turned less than this (rad), by the initial
   * poses: on the sparse real logs (aces: a keyframe every 0.7 m and 15 deg) they made the
   * relations 0.43 -> 0.51-0.88 m; along corridors, where they matter, the robot turns little. */
  double sequential_max_turn = deg2rad(30.0);
  int max_pairs = 6;              ///< per keyframe, besides the sequential ones
  int min_loop_index_gap = 15;    ///< non-consecutive pairs are apart by this many keyframes
  double min_pair_overlap = 0.4;  ///< a loop pair needs this fraction of its points matched
  std::vector<double> gates = {0.3, 0.15, 0.08, 0.05};  ///< correspondence gates (m), per round
  /** Ceres iterations per round at most (a round ends sooner once converged: 3-4 on the paper
   * scenario). A path segment whose initial values are far off swings back slowly when the
   * longer links make it stiff (measured: a room 19 m off, 0.16 m left after 20 per round,
   * 0.003 m after 50). */
  int solver_iterations = 50;
  /** Rounds of the last stage, everything free at the finest gate (0: the sensors are fitted
   * to the refined robot path and do not correct it; refineSharing runs them with
   * refineJointRounds, the path's own problem with the sensors added). Default 0: they do not
   * make the path better. Measured (`scripts/bench claimb`, 2 rounds): paper scenario seeds
   * 1-12, ATE lower than the same rounds without the sensors in 8 of 12 (median 0.0079 vs
   * 0.0081 m), the worst sensor closer than with 0 rounds in 8 of 12 (max 0.014 vs 0.012 m);
   * 5 random buildings (profile real): lower in 3 of 5. With localise_scans (2026-12-23): 7 of 12
   * (median 0.0045 vs 0.0052 m), 3 of 5 (0.0042 vs 0.0038 m); the SE(2)-aligned ATE lower in 11 of
   * 12 and 5 of 5 (0.0035 vs 0.0040, 0.0034 vs 0.0037 m): they make the map's shape better, the
   * unaligned ATE measures the gauge (the map turned about the first keyframe). Kept at 0: the
   * worst sensor's error is better at the median (0.0054 vs 0.0071 m, 0.0024 vs 0.0027) but worse
   * at the maximum on the paper scenario (0.0141 vs 0.0122 m), and the rounds cost time. */
  int joint_rounds = 0;
  /** The trajectory's poses between the keyframes each matched against the two refined
   * keyframes around it (refine/scan_localisation.h, where the scans are given: refineSharing);
   * false: moved rigidly with the keyframe before (correctTrajectory). */
  bool localise_scans = true;
  /** ... their prior (the pose moved with the keyframe before) has this many times the motion
   * model's std-devs over the stretch from that keyframe. */
  double localise_prior_scale = 3.0;
  /** The refined path is kept only if it does not spread the robot's map (mapSpread) by more
   * than this fraction over the SLAM's path and the loop search's graph's; otherwise the sensors
   * are fitted to the graph's path, or the SLAM's (choosePath; a refinement that accepted wrong
   * loop closures on a sparse recording draws walls twice).
   * Measured (bench/refine.md, bench/reallogs.md): the wrong refinements of aces, fhw and orebro
   * +2.0 .. +3.7 %; good ones fall (intel -29 %, the paper scenario and its perfect-odometry
   * variant -6 .. -17 %). */
  double max_spread_increase = 0.01;
  /** Threads of the solves, the correspondences, the robot fits, the scans' localisation and
   * the loop search (LoopSearchParams::threads is set from it when read from an ini; default:
   * one per core, ini key `threads`, 0 = one per core). */
  int threads = hardwareThreads();
  /** The loops the SLAM missed, closed first (refine/loop_closure.h) when the path is refined. */
  LoopSearchParams loop;
  int min_sensor_points = 30;  ///< a sensor with fewer corresponding points keeps its pose
  /** A robot point that falls on a cell the sensor saw as free (log-odds below this, no static
   * cell in reach) conflicts with the sensor's pose; above `max_conflict_ratio` of conflicts
   * among conflicts + correspondences the pose is inconsistent (a wrong mode of its filter). */
  double free_log_odds = -1.0;
  /** ... and where the sensor never had a return within this distance (m): people walk where
   * it saw the floor free, and the robot sees them there too (measured on random buildings:
   * right sparse and room sensors had 27-40 % "conflicts", all on people). */
  double conflict_clearance = 0.1;
  double max_conflict_ratio = 0.15;
  RobotFootprint footprint;      ///< of the robot the sensors detect
  double detection_sigma = 0.02;  ///< std-dev of a detected return's distance to the outline (m)
  int detection_points = 12;      ///< returns used per detection (evenly)
  /** A sensor pinned by fewer residuals (its own scan points + detection returns) is reported
   * unobservable whatever its covariance says: a few points of a room that the robot saw
   * through a door fit somewhere, precisely and wrongly (measured on the views scenario: 131
   * residuals, 11.8 m off; well-placed sensors have thousands). */
  int min_observable_residuals = 300;
  /** (m) A sensor fitted to the path whose std-dev along its weakest direction is 3 or more
   * times the one across it is fitted again from this far either side along it (0: never).
   * Along a corridor the cost is nearly flat where the robot's points and the sensor's map
   * overlap: the fit stops wherever it started, the points the shift moved out of the gate no
   * longer counting against it. The fit kept is the one with the most corresponding points net
   * of conflicts (the paper's count of corresponding cells); fits within 2 % of its count that
   * stopped apart widen its covariance along that direction to half their spread, so a plateau
   * longer than 2 x unobservable_std_xy is `unobservable` (restartAlongWeakest). The count is
   * also taken every centimetre within this far either side, and a peak well above it fitted
   * from. Measured on a 100-sensor random building: 6 sensors had converged 0.034-0.19 m off
   * with 1 mm of std along their corridor; restarted, none converged more than 0.03 m off, and
   * the one 0.051 m off is unobservable. */
  double restart_shift = 0.15;
  double unobservable_std_xy = 0.05;           ///< (m) see the file comment
  double unobservable_std_yaw = deg2rad(1.0);  ///< (rad)
};

/** \brief What the refinement says about one sensor. */
struct RefinedSensor {
  int id = 0;
  Pose2 before, pose;
  bool refined = false;  ///< false: too few correspondences, pose = before
  /** Covariance of the pose from its residuals' information (conditional on the robot path),
   * x, y, yaw in m and rad; scaled by the residuals' unit variance. */
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  bool observable = true;
  double weak_std_xy = 0.0;     ///< std-dev (m) along the weakest horizontal direction
  double weak_direction = 0.0;  ///< that direction in the map frame (rad, in [0, pi))
  double yaw_std = 0.0;         ///< (rad)
  size_t residuals = 0;         ///< corresponding robot scan points
  size_t conflicts = 0;         ///< robot points in the sensor's free space (see params)
  bool consistent = true;       ///< conflictRatio() <= max_conflict_ratio
  double conflictRatio() const {
    return residuals + conflicts ? static_cast<double>(conflicts) / (residuals + conflicts) : 0.0;
  }
  size_t keyframes = 0;  ///< keyframes that saw the sensor's local map
  double rms = 0.0;      ///< point-to-line RMS at the solution (m)
  size_t detections = 0;      ///< robot detections used (their returns are residuals too)
  double clock_offset = 0.0;  ///< refined (s); the input's when there are no detections
  bool clock_fixed = false;   ///< held at the input's (RefineSensor::clock_fixed)
};

/** \brief The odometry's systematic errors (Borenstein's UMBmark types): what the joint problem
 * found, the odometry's reading = truth x (1 + scale_error) in translation, the heading gains
 * drift rad per metre driven forward, the rotations read (1 + rotation_scale_error) x truth. */
struct OdometryCalibration {
  bool estimated = false;  ///< false: held at zero (off, path too short, or no path refined)
  double scale_error = 0.0, drift = 0.0, rotation_scale_error = 0.0;
  double scale_error_std = 0.0, drift_std = 0.0, rotation_scale_error_std = 0.0;
};

struct JointRefineResult {
  bool ok = false;
  std::string message;                          ///< why not ok, or Ceres' brief report
  std::vector<Pose2> keyframes;                 ///< refined, same order as the input
  std::vector<RefinedSensor> sensors;           ///< same order as the input
  size_t scan_pairs = 0;                        ///< keyframe pairs matched in the last round
  size_t loop_pairs = 0;                        ///< of which non-consecutive (loop closures)
  size_t rejected_pairs = 0;                    ///< loop candidates rejected for too little overlap
  /** Of the rejected ones, the loop search's closures held by their own match instead. */
  size_t held_closures = 0;
  /** The loop search before it (refine/loop_closure.h); its time is in seconds too. */
  LoopSearchCounts loop_search;
  /** Where the loop search's pose graph put the keyframes, when it closed loops the path
   * missed (empty otherwise): the refinement's start. */
  std::vector<Pose2> loop_keyframes;
  /** The loop search's closures matched as loop pairs (when it closed loops the path missed;
   * empty otherwise): what refineJointRounds is given to solve the same problem again. */
  std::vector<LoopClosure> closures;
  OdometryCalibration odometry;                 ///< with the refined path
  double initial_cost = 0.0, final_cost = 0.0;  ///< of the last round's problem
  double seconds = 0.0;
};

namespace refine_detail {
struct ScanTarget;  // (src/refine/scan_target.h)
}

/** \brief The keyframes' scans as matching targets (each point's line normal, a grid for the
 * nearest point): what refineJointly, refineJointRounds and localiseScans each build from the
 * keyframes' scans when they are not given one. They depend on the scans and on
 * points_per_scan, sensor_points_per_scan, normal_radius and max_line_rms only, not on the
 * poses: the refinement after the bag builds them once for its stages (they had been built
 * three times, 7 % of its CPU on the paper scenario). */
class KeyframeTargets {
 public:
  KeyframeTargets(const std::vector<RefineKeyframe>& keyframes, const JointRefineParams& p);
  ~KeyframeTargets();
  KeyframeTargets(const KeyframeTargets&) = delete;
  KeyframeTargets& operator=(const KeyframeTargets&) = delete;
  /** Throws std::invalid_argument naming \a who unless built from these keyframes' scans (the
   * same points) with \a p's four target parameters. */
  void check(const std::vector<RefineKeyframe>& keyframes, const JointRefineParams& p,
             const char* who) const;
  const refine_detail::ScanTarget& operator[](size_t k) const;
  size_t size() const;

 private:
  std::vector<refine_detail::ScanTarget> targets_;
  int points_per_scan_, sensor_points_per_scan_;
  double normal_radius_, max_line_rms_;
};

/** \brief A sensor's robot points at one pose, counted as the refinement counts them at its
 * finest gate (RefinedSensor::residuals, conflicts). */
struct SensorMatchCount {
  size_t residuals = 0, conflicts = 0;
  /** The paper's count of corresponding cells, net of the conflicting points. */
  double net() const { return static_cast<double>(residuals) - static_cast<double>(conflicts); }
};

/** \brief Counts sensor \a sensor's correspondences and conflicts with \a keyframes (at their
 * poses, their scans' \a targets) at any pose, without solving: the refinement's own matching
 * at the finest gate of \a p (its counts at a solution are these at its pose). Keeps references
 * to its arguments. */
class SensorMatchCounter {
 public:
  /** Throws std::invalid_argument unless \a targets are those of \a keyframes and \a p. */
  SensorMatchCounter(const std::vector<RefineKeyframe>& keyframes, const RefineSensor& sensor,
                     const KeyframeTargets& targets, const JointRefineParams& p);
  SensorMatchCount at(const Pose2& pose) const;  ///< none without a local map

 private:
  const std::vector<RefineKeyframe>& kfs_;
  const RefineSensor& sensor_;
  const KeyframeTargets& targets_;
  const JointRefineParams& p_;
  std::vector<char> usable_;  ///< per static cell (as the refinement's)
};

/** \brief What of the input is not finite, e.g. "keyframe 20's pose is not finite", or "" when all
 * is: each keyframe's stamp, pose, odometry, travelled and turned; each sensor's pose, range and
 * clock offset, and its detections' deltas, velocities and points. */
std::string nonFiniteInput(const std::vector<RefineKeyframe>& keyframes,
                           const std::vector<RefineSensor>& sensors = {});

/** \brief Refines \a keyframes (first one fixed) and \a sensors jointly, matching against
 * \a targets when given (else built; targets of other scans or parameters throw
 * std::invalid_argument). Never throws on data: fewer than two keyframes, or input that is not
 * finite (nonFiniteInput; the scans' points may be, they are left out), gives ok = false with
 * the reason and the input unchanged; so does a solution that is not finite. */
JointRefineResult refineJointly(const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<RefineSensor>& sensors,
                                const JointRefineParams& p = {},
                                const KeyframeTargets* targets = nullptr);

/** \brief The last stage of refineJointly alone: `joint_rounds` rounds at the finest gate with
 * the path, the sensors and the odometry's systematic errors all free, from the poses given
 * (a path refined by refineJointly without the sensors, the sensors fitted to it) and with what
 * that refinement had besides its scan pairs: the loop search's \a closures and the odometry
 * calibration \a odometry as the start. With \a sensors empty: the same rounds without them,
 * what the sensors' residuals are compared with (claim B). The loop search is not run again.
 * \a targets as refineJointly's. Never throws on data (ok = false as refineJointly; so do
 * closures that are not of these keyframes, closureProblem). */
JointRefineResult refineJointRounds(const std::vector<RefineKeyframe>& keyframes,
                                    const std::vector<RefineSensor>& sensors,
                                    const JointRefineParams& p,
                                    const std::vector<LoopClosure>& closures,
                                    const OdometryCalibration& odometry,
                                    const KeyframeTargets* targets = nullptr);

/** \brief How spread the robot's map is when each keyframe's scan is placed at \a poses: the
 * number of distinct \a cell x \a cell cells hit by the scan points within \a max_range of
 * their keyframe, per point. A consistent path draws every wall once (low); a torn one or a
 * wrong loop closure draws walls twice (higher). No ground truth needed. The same for any
 * number of \a threads. */
double mapSpread(const std::vector<RefineKeyframe>& keyframes, const std::vector<Pose2>& poses,
                 double cell = 0.05, double max_range = 10.0, int threads = 1);

/** The robot paths a refinement chooses from: the SLAM's, the loop search's pose graph's, and
 * the one refined from that graph. */
enum class PathChoice { kRefined, kLoopGraph, kSlam };

/** \brief The path to keep, by the map spread (mapSpread) at each (\a spread_loops <= 0: the
 * loop search closed no loop the path missed): the refined one unless it spreads the map more
 * than \a max_increase (a fraction) over the lower of the other two; then the graph's unless it
 * spreads it more than that over the SLAM's; else the SLAM's. */
PathChoice choosePath(double spread_slam, double spread_loops, double spread_refined,
                      double max_increase);

/** \brief Moves each pose of a trajectory rigidly with the keyframe at or before its stamp
 * (before: \a kf_before, after: \a kf_after, stamps \a kf_stamps ascending): the SLAM's path
 * between keyframes is odometry from the last one, so this is the better path (lower ATE),
 * with a small step at each keyframe. \a blend: between two keyframes the two corrections are
 * blended by time instead, a path without steps (what the robot's detections are paired with:
 * the steps cut a room sensor's fit, seen through a door, to 57 % coverage). */
std::vector<std::pair<double, Pose2>> correctTrajectory(
    const std::vector<std::pair<double, Pose2>>& traj, const std::vector<double>& kf_stamps,
    const std::vector<Pose2>& kf_before, const std::vector<Pose2>& kf_after, bool blend = false);

}  // namespace ispace_mapshare
