#include "ispace_mapshare/refine/sharing_refinement.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <future>
#include <limits>
#include <map>
#include <memory>

#include "detail.h"
#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

namespace {
/** The fit's robot detections as residuals of \a s: each hung on the keyframe at or before its
 * time on the robot's clock, stamp - clock offset (up to \a max_detections, evenly over the
 * run). */
void attachDetections(const RobotTargetFit& fit, const std::vector<RobotCandidate>& cands,
                      const std::vector<RefineKeyframe>& kfs, const RobotMotionAt& motion,
                      int max_detections, double assumed_clock_std, RefineSensor& s) {
  s.clock_offset = fit.clock_offset;
  // The fit's std-dev takes the path as exact; the path's own error along the way is not in it
  // (measured: 0.05-0.09 s on the views scenario). The refinement's prior is kept loose.
  s.clock_offset_std = std::max(0.05, std::min(fit.clock_offset_std, 0.3));
  if (!fit.clock_observable) {  // held at 0: its assumed std-dev goes into the covariance
    s.clock_fixed = true;
    s.clock_offset_std = assumed_clock_std;
    s.clock_velocity = fit.velocity;
  }
  for (size_t k : refine_detail::evenly(fit.inliers.size(), max_detections)) {
    const RobotCandidate& c = cands[fit.inliers[k]];
    const double t = c.stamp - fit.clock_offset;
    const auto it = std::upper_bound(kfs.begin(), kfs.end(), t,
                                     [](double v, const RefineKeyframe& k) { return v < k.stamp; });
    if (it == kfs.begin()) continue;
    RefineSensor::Detection d;
    Pose2 robot;
    if (!motion(t, robot, &d.velocity)) continue;
    d.keyframe = static_cast<size_t>(it - kfs.begin()) - 1;
    d.delta = kfs[d.keyframe].pose.inverse().compose(robot);
    d.points = c.points;
    s.detections.push_back(std::move(d));
  }
}

/** Seconds since \a t, and \a t moved to now. */
double lap(std::chrono::steady_clock::time_point& t) {
  const auto now = std::chrono::steady_clock::now();
  const double s = std::chrono::duration<double>(now - t).count();
  t = now;
  return s;
}

/** The joint rounds (refineJointRounds) from the refined path \a kfs and the sensors fitted to
 * it (out.result), with the path's loop closures and odometry calibration: the sensors move the
 * path. Kept unless they spread the robot's map more than max_spread_increase over the path
 * they started from (the sensors fitted to that path stay then). \a also_without: the same
 * rounds without the sensors, into out.without_sensors. */
template <typename Spread>
void jointRounds(const std::vector<RefineKeyframe>& kfs, std::vector<RefineSensor> sensors,
                 const JointRefineParams& p, const JointRefineResult& path, const Spread& spread,
                 bool also_without, const KeyframeTargets& targets, SharingRefinement& out) {
  for (size_t k = 0; k < sensors.size(); ++k)
    if (out.result.sensors[k].refined) sensors[k].pose = out.result.sensors[k].pose;
  JointRefineResult joint =
      refineJointRounds(kfs, sensors, p, path.closures, path.odometry, &targets);
  if (!joint.ok) return;
  out.joint_ran = true;
  out.spread_joint = spread(joint.keyframes);
  out.joint_rejected = out.spread_joint > out.spread_after * (1.0 + p.max_spread_increase);
  if (!out.joint_rejected) {
    for (size_t k = 0; k < sensors.size(); ++k) {
      joint.sensors[k].before = out.result.sensors[k].before;
      if (!out.result.sensors[k].refined) joint.sensors[k] = out.result.sensors[k];
    }
    joint.loop_search = path.loop_search;
    joint.seconds += out.result.seconds;
    out.result = std::move(joint);
  } else {
    out.result.seconds += joint.seconds;
  }
  if (!also_without) return;
  auto t = std::chrono::steady_clock::now();
  out.without_sensors = refineJointRounds(kfs, {}, p, path.closures, path.odometry, &targets);
  out.has_without = out.without_sensors.ok;
  out.times.report_only += lap(t);
}
}  // namespace

void KeyframeRecorder::add(double stamp, const Pose2& odom,
                           const std::vector<Point2>& scan_in_base, double travelled,
                           double turned) {
  RefineKeyframe k;
  k.stamp = stamp;
  k.odom = odom;
  k.scan = scan_in_base;
  k.travelled = travelled;
  k.turned = turned;
  kfs_.push_back(std::move(k));
}

namespace {
/** A sensor's fit is restarted when its std-dev along the weakest direction is at least this
 * many times the one across it. */
constexpr double kRestartAnisotropy = 3.0;
/** (m) Step of the count along its weakest direction (restartAlongWeakest). */
constexpr double kAlongStep = 0.01;
/** Fits whose counts net of conflicts are within this fraction of the best one's are on its
 * plateau (restartAlongWeakest): they widen its covariance, and a count along the way is
 * fitted from only when it beats the fit's by more. */
constexpr double kPlateau = 0.02;

/** The paper's count of corresponding cells, net: a fit's corresponding points less its
 * conflicting ones (how the fits of one sensor from several starts are told apart). */
double netCorrespondences(const RefinedSensor& r) {
  return static_cast<double>(r.residuals) - static_cast<double>(r.conflicts);
}

/** A carried start (carriedWithPath) this far from the calibration's pose is fitted from that
 * pose too (m, rad): nearer, the two fits end in the same place. */
constexpr double kStartsApartXy = 0.05, kStartsApartYaw = 0.0175;

/** Sensor \a s refined at \a start against the path held fixed (\a targets: the keyframes'
 * scans as targets, when the caller has them). */
RefinedSensor fitAt(const std::vector<RefineKeyframe>& kfs, RefineSensor s, const Pose2& start,
                    const JointRefineParams& p, const KeyframeTargets* targets = nullptr) {
  JointRefineParams q = p;
  q.refine_path = false;
  s.pose = start;
  return refineJointly(kfs, {s}, q, targets).sensors.at(0);
}
}  // namespace

void restartAlongWeakest(const std::vector<RefineKeyframe>& kfs,
                         const std::vector<RefineSensor>& sensors, const JointRefineParams& p,
                         const KeyframeTargets& targets, std::vector<RefinedSensor>& fits) {
  if (!(p.restart_shift > 0.0)) return;
  JointRefineParams q = p;
  q.threads = 1;  // one sensor's solve per thread
  q.count_pairs = false;
  const auto score = netCorrespondences;
  parallelFor(fits.size(), p.threads, [&](size_t k, int) {
    RefinedSensor& base = fits[k];
    if (!base.refined || !base.consistent) return;
    // Only a view much weaker along one direction than across it (a corridor's) has a plateau
    // to stop on (measured on a 100-sensor building: the five sensors the restarts moved by
    // more than 5 mm had 6.9-9.2 times the std-dev along their weakest direction as across
    // it; paper scenario seed 1's sensors 1.1-2, the restarts moved them 0.1-4 mm).
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(
        base.covariance.topLeftCorner<2, 2>());
    if (es.eigenvalues()(1) < kRestartAnisotropy * kRestartAnisotropy * es.eigenvalues()(0))
      return;
    const Point2 d{std::cos(base.weak_direction), std::sin(base.weak_direction)};
    const auto along = [&base, &d](double t) {  // the fit's pose moved t along the direction
      return Pose2{base.pose.x + t * d.x, base.pose.y + t * d.y, base.pose.yaw};
    };
    std::vector<RefinedSensor> all{base};
    for (const double side : {-1.0, 1.0}) {
      RefinedSensor r = fitAt(kfs, sensors[k], along(side * p.restart_shift), q, &targets);
      if (r.refined && r.consistent) all.push_back(std::move(r));
    }
    size_t best = 0;  // (the first fit on a tie)
    for (size_t i = 1; i < all.size(); ++i)
      if (score(all[i]) > score(all[best])) best = i;
    // The count along the way, every kAlongStep within restart_shift either side: a peak off
    // the fit's plateau, narrower than the restarts' basins, is fitted from at the finest gate
    // alone (the wider gates pair points with the structure beside theirs and slide the fit off
    // it), and that fit kept if it too is off the plateau (measured, a 100-sensor random
    // building, seed 2: a sensor fitted 0.16 m off along its corridor, whose restarts slid to
    // 0.08 m off, fitted from the count's peak 14 cm away: 2.5 % more points net, 0.027 m off;
    // fits from peaks that ended within 2 % moved two others from 1 to 8-10 mm off).
    // (The counter's count at a fit's pose is the fit's own: score(base).)
    const SensorMatchCounter counter(kfs, sensors[k], targets, q);
    const int steps = static_cast<int>(std::floor(p.restart_shift / kAlongStep));
    const double here = score(base);
    double peak = here;
    int at = 0;
    for (int i = -steps; i <= steps; ++i) {
      if (i == 0) continue;
      const double v = counter.at(along(i * kAlongStep)).net();
      if (v > peak) peak = v, at = i;
    }
    if (at != 0 && peak > here + kPlateau * std::fabs(here)) {
      JointRefineParams fine = q;
      fine.gates = {q.gates.back()};
      RefinedSensor r = fitAt(kfs, sensors[k], along(at * kAlongStep), fine, &targets);
      const double most = score(all[best]);
      if (r.refined && r.consistent && score(r) > most + kPlateau * std::fabs(most)) {
        all.push_back(std::move(r));
        best = all.size() - 1;
      }
    }
    RefinedSensor kept = all[best];
    kept.before = base.before;
    // The fits that explain nearly as many points: how far apart they stopped along the way.
    double lo = 0.0, hi = 0.0;
    const Point2 w{std::cos(kept.weak_direction), std::sin(kept.weak_direction)};
    for (const RefinedSensor& r : all) {
      if (score(r) < (1.0 - kPlateau) * score(kept)) continue;
      const double along = (r.pose.x - kept.pose.x) * w.x + (r.pose.y - kept.pose.y) * w.y;
      lo = std::min(lo, along);
      hi = std::max(hi, along);
    }
    const double half = 0.5 * (hi - lo);
    const double var = kept.weak_std_xy * kept.weak_std_xy;
    if (half * half > var) {
      const Eigen::Vector2d v(w.x, w.y);
      kept.covariance.topLeftCorner<2, 2>() += (half * half - var) * v * v.transpose();
      kept.weak_std_xy = half;
      kept.observable = kept.observable && half <= p.unobservable_std_xy;
    }
    base = std::move(kept);
  });
}

Pose2 carriedWithPath(const Pose2& s, double range, const std::vector<Pose2>& before,
                      const std::vector<Pose2>& after) {
  std::vector<Pose2> moved;
  size_t nearest = 0;
  double best = std::numeric_limits<double>::infinity();
  const auto carried = [&](size_t k) { return after[k].compose(before[k].inverse().compose(s)); };
  for (size_t k = 0; k < before.size() && k < after.size(); ++k) {
    const double d = std::hypot(before[k].x - s.x, before[k].y - s.y);
    if (d <= range) moved.push_back(carried(k));
    if (d < best) best = d, nearest = k;
  }
  if (moved.empty()) return std::isfinite(best) ? carried(nearest) : s;
  return weightedPoseMean(moved, std::vector<double>(moved.size(), 1.0));
}

SharingRefinement refineSharing(MapSharing& sharing, const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<std::pair<double, Pose2>>& traj,
                                const JointRefineParams& p, bool also_without_sensors,
                                const std::vector<TimedScan>* scans) {
  SharingRefinement out;
  auto clock = std::chrono::steady_clock::now();
  const std::map<double, Pose2> by_stamp(traj.begin(), traj.end());
  std::vector<RefineKeyframe> kfs;
  kfs.reserve(keyframes.size());
  for (const RefineKeyframe& k : keyframes) {
    const auto it = by_stamp.find(k.stamp);
    if (it == by_stamp.end()) continue;
    kfs.push_back(k);
    kfs.back().pose = it->second;
    out.kf_stamps.push_back(k.stamp);
    out.kf_before.push_back(it->second);
  }
  if (kfs.size() < 2) {
    out.skipped = "fewer than two robot keyframes on the trajectory";
    out.trajectory = traj;
    return out;
  }
  // The keyframes' scans as targets, for every stage below (they do not depend on the poses).
  const KeyframeTargets targets(kfs, p);
  const auto spread = [&kfs, &p](const std::vector<Pose2>& poses) {  // (only the scans of kfs)
    return mapSpread(kfs, poses, 0.05, 10.0, p.threads);
  };
  JointRefineParams pd = p;
  const RobotDetectionParams& dp = sharing.params().detection;
  pd.footprint = dp.footprint;
  pd.detection_sigma = dp.point_sigma;
  pd.detection_points = dp.max_points_per_detection;
  // The robot's path first, alone: the sensors' detections of the robot are paired with it by
  // time, and the SLAM's own path can be decimetres off along the way (measured: a random
  // building whose RBPF path was 0.62 m off; the fits against it put two sensors 0.4 m off
  // with a clock offset absorbing the rest).
  double path_seconds = 0.0;
  bool moved = false;  // a path other than the SLAM's kept
  JointRefineResult path;  // the robot's path alone (its loop_* counts are the loop search's)
  if (p.refine_path) {
    JointRefineParams q = pd;
    q.use_sensors = false;
    path = refineJointly(kfs, {}, q, &targets);
    if (!path.ok) {
      out.skipped = path.message;
      out.trajectory = traj;
      return out;
    }
    path_seconds = path.seconds;
    out.spread_before = spread(out.kf_before);
    out.spread_after = spread(path.keyframes);
    // The graph's path is a candidate too: on the sparse real logs the path's scan pairs can
    // bend a good start (edmonton: the graph 0.54 m from the truth where the SLAM's was 0.70,
    // refined from it 9.1 m; map spread 0.7549 / 0.7684 / 0.7758).
    if (!path.loop_keyframes.empty()) out.spread_loops = spread(path.loop_keyframes);
    const PathChoice choice =
        choosePath(out.spread_before, out.spread_loops, out.spread_after, p.max_spread_increase);
    out.path_rejected = choice != PathChoice::kRefined;  // the sensors are fitted to another
    out.path_from_loops = choice == PathChoice::kLoopGraph;
    const std::vector<Pose2>* kept = choice == PathChoice::kRefined    ? &path.keyframes
                                     : choice == PathChoice::kLoopGraph ? &path.loop_keyframes
                                                                        : nullptr;
    moved = kept != nullptr;
    if (moved)
      for (size_t k = 0; k < kfs.size(); ++k) kfs[k].pose = (*kept)[k];
  }
  out.times.path = lap(clock);
  std::vector<Pose2> path_poses;
  for (const RefineKeyframe& k : kfs) path_poses.push_back(k.pose);
  // The poses between the keyframes depend on the keyframes alone, and without joint rounds the
  // sensors' stage holds them fixed: they are matched on their own thread meanwhile (its robot
  // fits and solves leave a core idle part of the time), against the poses that stage returns
  // (its blocks' angles wrapped once more), checked bit for bit before use.
  std::vector<Pose2> early_poses;
  std::future<std::pair<std::vector<std::pair<double, Pose2>>, ScanLocalisationCounts>> early;
  if (scans && p.localise_scans && p.joint_rounds == 0) {
    for (const Pose2& q : path_poses) early_poses.push_back({q.x, q.y, wrapAngle(q.yaw)});
    early = std::async(std::launch::async, [&, kf_before = out.kf_before] {
      ScanLocalisationCounts c;
      auto t = localiseScans(traj, kfs, kf_before, early_poses, *scans, p, &c, &targets);
      return std::make_pair(std::move(t), c);
    });
  }
  const std::vector<std::pair<double, Pose2>> path_traj =
      moved ? correctTrajectory(traj, out.kf_stamps, out.kf_before, path_poses, true) : traj;
  const Calibration cal = sharing.calibration();
  // Each sensor's start: its calibration's pose, in the refined path's frame.
  std::vector<Pose2> start(sharing.size());
  for (size_t i = 0; i < sharing.size(); ++i)
    start[i] = moved ? carriedWithPath(cal.sensors[i].pose, sharing.monitoringRange(i),
                                       out.kf_before, path_poses)
                     : cal.sensors[i].pose;
  const TrajectoryMotion path_motion(path_traj, dp.max_trajectory_gap);
  const RobotMotionAt motion = path_motion.function();
  // Each sensor's fit to the robot's detections: independent of the others, on the threads.
  std::vector<RobotTargetFit> robot_fits(sharing.size());
  std::vector<size_t> to_fit;
  for (size_t i = 0; i < sharing.size(); ++i)
    if (dp.enabled && sharing.localMap(i) && !sharing.robotCandidates(i).candidates().empty())
      to_fit.push_back(i);
  parallelFor(to_fit.size(), p.threads, [&](size_t k, int) {
    const size_t i = to_fit[k];
    const SensorStatus& st = sharing.status(i);
    const RobotCandidateStore& store = sharing.robotCandidates(i);
    const Pose2& guess = start[i];
    const bool use_guess = st.estimate.accepted > 0 || st.config.has_initial_pose;
    robot_fits[i] = fitSensorToRobot(store.candidates(), motion, dp, use_guess ? &guess : nullptr,
                                     lineOfSight(sharing.localMap(i), dp.footprint.radius()),
                                     store.scanStamps());
  });
  out.times.robot_fits = lap(clock);
  std::vector<RefineSensor> sensors;
  for (size_t i = 0; i < sharing.size(); ++i) {
    const SensorStatus& st = sharing.status(i);
    const auto map = sharing.localMap(i);
    if (!map) continue;
    const bool matched = st.estimate.accepted > 0;
    const RobotTargetFit& fit = robot_fits[i];
    const auto& cands = sharing.robotCandidates(i).candidates();
    if (!matched && !fit.ok) continue;
    RefineSensor s;
    s.id = st.config.id;
    // The robot's fit is the start when there is one: from the search it is where the robot is
    // seen (a filter slides along a corridor; the robot's body does not), from the filter's pose
    // it is that pose refined on the detections (measured: filters restarted by the live fits
    // 0.2-0.35 m off handed to the refinement as they were, in 12 of 200 sensors).
    s.pose = fit.ok ? fit.pose : start[i];
    s.map = map;
    s.range = sharing.monitoringRange(i);
    if (fit.ok)
      attachDetections(fit, cands, kfs, motion, dp.max_detections, dp.assumed_clock_std, s);
    sensors.push_back(s);
    out.sensor_index.push_back(i);
    out.robot_fits.push_back(fit);
  }
  // The sensors against that path held fixed; with joint_rounds, then all together (below).
  JointRefineParams q = pd;
  q.refine_path = false;
  q.joint_rounds = 0;
  // The pairs at the refined path kept were counted by its refinement (with the loop search's
  // closures, which this problem does not have), and its odometry calibration estimated.
  const bool counted = p.refine_path && !out.path_rejected;
  q.count_pairs = !counted;
  out.result = refineJointly(kfs, sensors, q, &targets);
  if (!out.result.ok) {
    out.skipped = out.result.message;
    out.trajectory = traj;
    return out;
  }
  // The carried start is right for a pose matched in the SLAM's map and wrong for one that is
  // still the user's guess, given in the building's frame (measured, freiburg-079 with fixed
  // sensors: a tracking filter at its guess 0.9 m from the truth, where the SLAM had torn the
  // map, carried 8.7 m off). Where the two starts are apart, the sensor is fitted from the
  // calibration's pose too; the fit kept is the one that fits (refined, consistent) with the
  // most correspondences net of conflicts, the carried one on a tie.
  std::vector<size_t> apart;
  for (size_t k = 0; k < sensors.size(); ++k) {
    const size_t i = out.sensor_index[k];
    const PoseError e = poseError(start[i], cal.sensors[i].pose);
    if (!out.robot_fits[k].ok && (e.xy > kStartsApartXy || e.yaw > kStartsApartYaw))
      apart.push_back(k);
  }
  {
    JointRefineParams one = q;
    one.threads = 1;
    one.count_pairs = false;
    parallelFor(apart.size(), p.threads, [&](size_t n, int) {
      const size_t k = apart[n];
      RefinedSensor& carried = out.result.sensors[k];
      RefinedSensor r = fitAt(kfs, sensors[k], cal.sensors[out.sensor_index[k]].pose, one,
                              &targets);
      const bool fits = r.refined && r.consistent;
      if (fits && (!(carried.refined && carried.consistent) ||
                   netCorrespondences(r) > netCorrespondences(carried)))
        carried = std::move(r);
    });
  }
  restartAlongWeakest(kfs, sensors, q, targets, out.result.sensors);
  out.result.seconds += path_seconds;
  if (counted) {
    out.result.scan_pairs = path.scan_pairs;
    out.result.loop_pairs = path.loop_pairs;
    out.result.rejected_pairs = path.rejected_pairs;
    out.result.held_closures = path.held_closures;
    out.result.odometry = path.odometry;
  }
  out.result.loop_search = path.loop_search;
  if (p.joint_rounds > 0 && counted && !sensors.empty())
    jointRounds(kfs, sensors, pd, path, spread, also_without_sensors, targets, out);
  if (!p.refine_path) {
    out.spread_before = spread(out.kf_before);
    out.spread_after = spread(out.result.keyframes);
  }
  out.ran = true;
  out.times.sensors = lap(clock) - out.times.report_only;
  // The poses between the keyframes: moved with them, then each scan matched against them.
  const auto corrected = [&](const std::vector<Pose2>& after, ScanLocalisationCounts* counts) {
    return scans && p.localise_scans
               ? localiseScans(traj, kfs, out.kf_before, after, *scans, p, counts, &targets)
               : correctTrajectory(traj, out.kf_stamps, out.kf_before, after);
  };
  const auto same = [](const std::vector<Pose2>& a, const std::vector<Pose2>& b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](auto& u, auto& v) {
             return u.x == v.x && u.y == v.y && u.yaw == v.yaw;
           });
  };
  bool localised = false;
  if (early.valid()) {
    auto [t, c] = early.get();
    localised = same(early_poses, out.result.keyframes);
    if (localised) {
      out.trajectory = std::move(t);
      out.localised = c;
    }
  }
  if (!localised) out.trajectory = corrected(out.result.keyframes, &out.localised);
  out.times.localise = lap(clock);  // (the wait for it, when it ran beside the sensors)
  for (size_t k = 0; k < sensors.size(); ++k) {
    const RefinedSensor& r = out.result.sensors[k];
    if (!r.refined) {  // nothing corresponds; the sensor's free space says it is wrong
      if (!r.consistent && static_cast<int>(r.conflicts) >= p.min_sensor_points)
        sharing.applyRefinement(out.sensor_index[k], r.before,
                                cal.sensors[out.sensor_index[k]].covariance,
                                SensorState::kInconsistent);
      continue;
    }
    const SensorState st = !r.consistent   ? SensorState::kInconsistent
                           : !r.observable ? SensorState::kUnobservable
                                           : SensorState::kConverged;
    sharing.applyRefinement(out.sensor_index[k], r.pose, r.covariance, st,
                            r.detections && !r.clock_fixed
                                ? r.clock_offset
                                : std::numeric_limits<double>::quiet_NaN());
  }
  // With joint_rounds = 0 the sensors do not move the path: "without" is the same solution.
  if (out.has_without) {
    auto t = std::chrono::steady_clock::now();
    out.trajectory_without = corrected(out.without_sensors.keyframes, nullptr);
    out.times.report_only += lap(t);
  }
  return out;
}

}  // namespace ispace_mapshare

namespace ispace_mapshare {

namespace {
/** The robot as negative evidence for a pose found from the static map alone: where the
 * refined trajectory drove the robot through that pose's line of sight, the sensor should have
 * detected it. Mostly unseen: the pose is not the sensor's (state inconsistent). A sensor with
 * no candidate at all is left alone (it may be mounted above the robot). */
void checkAgainstRobot(const MapSharing& sharing, size_t i, const SharingRefinement& ref,
                       const LocalMap::ConstPtr& lm, Relocation& r) {
  const RobotDetectionParams& dp = sharing.params().detection;
  const RobotCandidateStore& store = sharing.robotCandidates(i);
  if (!dp.enabled || store.candidates().empty() || r.state == SensorState::kAmbiguous) return;
  const TrajectoryMotion refined(ref.trajectory, dp.max_trajectory_gap);
  const RobotMotionAt motion = refined.function();
  const RobotTargetFit v = fitSensorToRobot(store.candidates(), motion, dp, &r.after,
                                            lineOfSight(lm, dp.footprint.radius()),
                                            store.scanStamps(), /*search=*/false);
  r.robot_in_view = v.in_view_scans;
  r.robot_coverage = v.coverage;
  if (robotUnseen(v, dp)) r.state = SensorState::kInconsistent;
}

/** Whether the refinement placed sensor \a i with enough detections of the robot, consistently
 * with the sensor's own free space: no global search is needed. */
bool placedByRobot(const SharingRefinement& ref, size_t i, const RobotDetectionParams& dp) {
  for (size_t k = 0; k < ref.sensor_index.size(); ++k) {
    if (ref.sensor_index[k] != i) continue;
    const RefinedSensor& r = ref.result.sensors.at(k);
    return r.refined && r.consistent &&
           static_cast<int>(r.detections) >= dp.min_detections;
  }
  return false;
}
}  // namespace

int keptMode(const std::vector<Relocation::Mode>& modes) {
  for (size_t k = 0; k < modes.size(); ++k)
    if (modes[k].fits()) return static_cast<int>(k);
  return -1;
}

std::vector<Relocation> relocateSensors(MapSharing& sharing, const SharingRefinement& ref,
                                        const std::vector<RefineKeyframe>& keyframes,
                                        const GridMap& map, const JointRefineParams& p,
                                        const RelocationParams& rp) {
  std::vector<Relocation> out;
  if (!ref.ran || map.empty()) return out;
  std::vector<RefineKeyframe> kfs;  // at their refined poses
  for (const RefineKeyframe& k : keyframes) {
    const auto it = std::lower_bound(ref.kf_stamps.begin(), ref.kf_stamps.end(), k.stamp);
    if (it == ref.kf_stamps.end() || *it != k.stamp) continue;
    kfs.push_back(k);
    kfs.back().pose = ref.result.keyframes[static_cast<size_t>(it - ref.kf_stamps.begin())];
  }
  const Calibration cal = sharing.calibration();
  // One search map for all the sensors searched, built for the first (its cost grows with the
  // map's area; it is in that sensor's search time). No margin around it: the points that fall
  // off the map at some translations are many over a whole map, and reading zeros for them cost
  // more than the checks (measured, intel, one sensor's search 0.25 -> 0.35 s with a margin of its
  // reach).
  std::unique_ptr<GlobalSearchMap> search_map;
  for (size_t i = 0; i < sharing.size(); ++i) {
    const SensorStatus& st = sharing.status(i);
    const auto lm = sharing.localMap(i);
    const bool inconsistent = cal.sensors[i].state == SensorState::kInconsistent;
    if (!lm || lm->staticCells().empty() || (!inconsistent && st.config.has_initial_pose)) continue;
    if (placedByRobot(ref, i, sharing.params().detection)) continue;
    const auto t0 = std::chrono::steady_clock::now();
    Relocation r;
    r.index = i;
    r.id = st.config.id;
    r.why = inconsistent ? "inconsistent" : "no initial guess";
    r.before = cal.sensors[i].pose;
    std::vector<Point2> pts;
    for (const StaticCell& c : lm->staticCells()) pts.push_back(c.centroid);
    const auto ts = std::chrono::steady_clock::now();
    if (!search_map) search_map = std::make_unique<GlobalSearchMap>(map, rp.search);
    r.search = search_map->search(pts);
    r.search_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count();
    r.map_width_m = map.width * map.resolution;
    r.map_height_m = map.height * map.resolution;
    r.map_resolution = map.resolution;
    RefineSensor s;
    s.id = st.config.id;
    s.map = lm;
    s.range = sharing.monitoringRange(i);
    std::vector<RefinedSensor> fits;
    for (const SearchCandidate* c : {&r.search.best, &r.search.second}) {
      if (!c->found) continue;
      const RefinedSensor& f = fits.emplace_back(fitAt(kfs, s, c->pose, p));
      r.modes.push_back({f.pose, c->score, f.refined, f.consistent, f.residuals, f.conflicts});
    }
    const int kept = keptMode(r.modes);
    const RefinedSensor* keep = kept < 0 ? nullptr : &fits[static_cast<size_t>(kept)];
    const long consistent = std::count_if(r.modes.begin(), r.modes.end(),
                                          [](const Relocation::Mode& m) { return m.fits(); });
    if (keep) {
      r.after = keep->pose;
      r.conflict_ratio = keep->conflictRatio();
      r.state = consistent == 2 && r.search.ambiguous(rp.ambiguity_margin) ? SensorState::kAmbiguous
                : keep->observable                                         ? SensorState::kConverged
                                   : SensorState::kUnobservable;
      checkAgainstRobot(sharing, i, ref, lm, r);
      sharing.applyRefinement(i, keep->pose, keep->covariance, r.state);
    } else {
      // Neither mode fits against the refined path: the pose kept is not confirmed. Two modes
      // that score alike (a symmetric building) make it ambiguous, else inconsistent; never
      // the converged the refinement may have given it at a mirrored pose.
      r.after = r.before;
      r.state = r.search.ambiguous(rp.ambiguity_margin) ? SensorState::kAmbiguous
                                                        : SensorState::kInconsistent;
      if (!fits.empty()) r.conflict_ratio = fits.front().conflictRatio();
      sharing.applyRefinement(i, r.before, cal.sensors[i].covariance, r.state);
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.push_back(r);
  }
  return out;
}

}  // namespace ispace_mapshare
