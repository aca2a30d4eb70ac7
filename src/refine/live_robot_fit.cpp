#include "ispace_mapshare/refine/live_robot_fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "detail.h"
#include "ispace_mapshare/refine/robot_target.h"

namespace ispace_mapshare {

namespace {
/** The candidates of every k-th scan, k such that at most \a max remain (coverage stays right:
 * a scan is kept with all its candidates). */
void thinByScans(const RobotCandidateStore& store, size_t max, std::vector<RobotCandidate>& cands,
                 std::vector<double>& stamps) {
  const size_t k = 1 + store.candidates().size() / std::max<size_t>(1, max);
  everyKthScan(store.scanStamps(), store.candidates(), k, stamps, cands);
}
}  // namespace

void validate(const LiveRobotFitParams& p) {
  const auto positive = [](double v, const char* name) {
    refine_detail::requirePositive("live robot fit", v, name);
  };
  positive(p.interval, "interval");
  positive(p.max_interval, "max_interval");
  positive(p.full_fit_interval, "full_fit_interval");
  positive(p.min_correction_xy, "min_correction_xy");
  positive(p.min_correction_yaw, "min_correction_yaw");
  positive(p.seed_sigma_xy, "seed_sigma_xy");
  positive(p.seed_sigma_yaw, "seed_sigma_yaw");
  positive(p.clock_step, "clock_step");
  if (p.ransac_iterations < 10)
    throw std::invalid_argument("live robot fit: ransac_iterations must be >= 10");
  if (p.max_detections < 15 || p.max_points_per_detection < 3)
    throw std::invalid_argument(
        "live robot fit: max_detections must be >= 15 and max_points_per_detection >= 3");
  if (p.max_candidates < 100)
    throw std::invalid_argument("live robot fit: max_candidates must be >= 100");
  if (p.max_interval < p.interval || p.max_interval < p.full_fit_interval)
    throw std::invalid_argument(
        "live robot fit: max_interval must be >= interval and >= full_fit_interval");
}

LiveRobotFitter::LiveRobotFitter(LiveRobotFitParams p) : p_(p) { validate(p_); }

std::vector<LiveRobotFitEvent> LiveRobotFitter::update(MapSharing& sharing, double now) {
  std::vector<LiveRobotFitEvent> out;
  // Coarser than the final fit (refine/sharing_refinement.cpp): a seed is a prior, refined there.
  RobotDetectionParams dp = sharing.params().detection;
  if (!p_.enabled || !dp.enabled || !std::isfinite(now)) return out;
  dp.clock_step = std::max(dp.clock_step, p_.clock_step);
  dp.ransac_iterations = std::min(dp.ransac_iterations, p_.ransac_iterations);
  dp.max_detections = std::min(dp.max_detections, p_.max_detections);
  dp.max_points_per_detection = std::min(dp.max_points_per_detection, p_.max_points_per_detection);
  s_.resize(sharing.size());
  const auto& traj = sharing.robotTrajectory();
  std::optional<TrajectoryMotion> live;  // prepared for the first sensor due a fit (called per scan)
  RobotMotionAt motion;
  const Calibration cal = sharing.calibration();  // sensor i's entry is read before its seed
  for (size_t i = 0; i < sharing.size(); ++i) {
    PerSensor& ps = s_[i];
    const SensorStatus& st = sharing.status(i);
    const RobotCandidateStore& store = sharing.robotCandidates(i);
    const auto map = sharing.localMap(i);
    if (st.finalized || st.refined || !map || now < ps.next || store.seen() == ps.seen ||
        store.candidates().size() < static_cast<size_t>(std::max(2, dp.min_detections)))
      continue;
    if (ps.interval <= 0.0) ps.interval = p_.interval, ps.full_interval = p_.full_fit_interval;
    ps.seen = store.seen();
    const auto t0 = std::chrono::steady_clock::now();
    if (!live) {
      live.emplace(traj, dp.max_trajectory_gap);
      motion = live->function();
    }
    const bool placed = st.placed();
    const Pose2 current = cal.sensors[i].pose;
    const bool guessed = placed || st.config.has_initial_pose;
    const RobotVisible visible = lineOfSight(map, dp.footprint.radius());
    std::vector<RobotCandidate> cands;
    std::vector<double> stamps;
    thinByScans(store, p_.max_candidates, cands, stamps);
    LiveRobotFitEvent e;
    e.sensor = i;
    e.stamp = now;
    e.before = e.pose = current;
    // A placed sensor is first checked as it is (its clock searched, no refinement): where it
    // explains the robot's detections there is nothing to correct, at a fraction of a fit's
    // cost. Every full_fit_interval the full fit (with the search) runs anyway: a pose that a
    // person walking the robot's path late agrees with passes the check too (measured: a sensor
    // 11.8 m off, 44 detections, where the right pose has 240).
    bool agrees = false;
    RobotTargetFit fit;
    if (placed && now < ps.next_full) {
      fit = fitSensorToRobot(cands, motion, dp, &current, visible, stamps, /*search=*/false);
      agrees = fit.ok;
    }
    if (!agrees) {
      fit = fitSensorToRobot(cands, motion, dp, guessed ? &current : nullptr, visible, stamps);
      const PoseError d = poseError(fit.pose, current);
      agrees = fit.ok && placed && d.xy <= p_.min_correction_xy && d.yaw <= p_.min_correction_yaw;
      ps.full_interval = fit.ok && !agrees ? p_.full_fit_interval
                                           : std::min(2.0 * ps.full_interval, p_.max_interval);
      ps.next_full = now + ps.full_interval;
      if (fit.ok) e.pose = fit.pose;
    }
    ++fits_;
    e.ok = fit.ok;
    e.detections = fit.detections;
    e.message = fit.message;
    // A configured guess bounds where a seed may go: 3 of its sigmas (measured in the demo: a
    // fit from 44 early detections put a sensor guessed 0.5 m off 6.2 m from its guess).
    const PoseError g = poseError(fit.pose, st.config.initial_pose);
    const bool beyond_guess =
        st.config.has_initial_pose &&
        (g.xy > std::max(3.0 * st.config.sigma_xy, p_.min_correction_xy) ||
         g.yaw > std::max(3.0 * st.config.sigma_yaw, p_.min_correction_yaw));
    if (fit.ok && beyond_guess && !agrees) e.message = "beyond 3 sigmas of the initial guess";
    if (fit.ok && !agrees && !beyond_guess) {  // the robot is seen where the estimate is not
      sharing.seedFromRobot(i, fit.pose, p_.seed_sigma_xy, p_.seed_sigma_yaw, now);
      e.seeded = true;
      ++seeds_;
      ps.interval = p_.interval;  // look again soon: the next check confirms or moves it
    } else {  // agrees, or no fit yet (too few detections so far, a sensor above the robot):
      ps.interval = std::min(2.0 * ps.interval, p_.max_interval);  // less often
    }
    ps.next = now + ps.interval;
    seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.push_back(e);
  }
  return out;
}

}  // namespace ispace_mapshare
