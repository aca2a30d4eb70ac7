#include "ispace_mapshare/core/map_sharing.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

const char* toString(MapSharingMode m) {
  switch (m) {
    case MapSharingMode::kProposed:
      return "proposed";
    case MapSharingMode::kCountOnly:
      return "count_only";
    case MapSharingMode::kNone:
      return "none";
  }
  return "unknown";
}

bool parseMapSharingMode(const std::string& s, MapSharingMode& out) {
  for (auto m : {MapSharingMode::kProposed, MapSharingMode::kCountOnly, MapSharingMode::kNone})
    if (s == toString(m)) {
      out = m;
      return true;
    }
  return false;
}

MapSharing::MapSharing(const std::vector<SensorConfig>& sensors, const MapSharingParams& p)
    : p_(p) {
  if (p_.mode == MapSharingMode::kCountOnly) {
    // The paper's conventional matching: the count of matched cells is the only likelihood.
    p_.filter.slope_proposal = false;
    p_.filter.refine = false;
    p_.filter.comparison.count_only = true;
  }
  // The robot as a target in the filters: not in the paper's conventional matching, and only
  // where the sensors' scans are searched for the robot at all.
  p_.filter.sighting.enabled = p_.filter.sighting.enabled && p_.detection.enabled &&
                               p_.mode != MapSharingMode::kCountOnly && p_.max_sightings > 0;
  p_.filter.sighting.footprint = p_.detection.footprint;
  sensors_.reserve(sensors.size());
  for (const auto& c : sensors) {
    LocalMapBuilderParams lp = p_.local_map;
    const double range =
        c.monitoring_range > 0.0 ? c.monitoring_range : p_.default_monitoring_range;
    lp.max_range = range;
    sensors_.emplace_back(lp, p.detection.max_candidates);
    sensors_.back().status.config = c;
    // A guess looser than the monitoring range does not say where the sensor is: searched for
    // as a sensor without a guess (refine/global_search.h), never bounded by it.
    if (c.has_initial_pose && c.sigma_xy > range)
      sensors_.back().status.config.has_initial_pose = false;
    sensors_.back().range = range;
    sensors_.back().status.estimate.mean = sensors_.back().status.estimate.best = c.initial_pose;
    sensors_.back().status.estimate.slope_diff = std::numeric_limits<double>::quiet_NaN();
  }
}

ScanError MapSharing::addSensorScan(size_t i, const LaserScan2D& scan) {
  Sensor& s = sensors_.at(i);
  const ScanError e = s.builder.insertScan(scan);
  if (e != ScanError::kOk) {
    ++s.status.rejected_scans;
    s.status.last_scan_error = e;
    return e;
  }
  ++s.status.scans;
  const size_t n = s.builder.scanCount();
  if (!s.external_map && n >= static_cast<size_t>(std::max(1, p_.min_local_map_scans)) &&
      (!s.map || n >= s.map_scans + static_cast<size_t>(std::max(1, p_.local_map_rebuild_scans)))) {
    s.map = s.builder.build();
    s.map_scans = n;
  }
  // The robot's body in this scan (kept for the final fit; the local map in use now tells the
  // static structure from what moves).
  if (!p_.detection.enabled || !s.map) return e;
  std::vector<RobotCandidate> c = extractRobotCandidates(scan, *s.map, p_.detection);
  if (p_.filter.sighting.enabled) {
    while (!s.recent.empty() && s.recent.front().first < scan.stamp - p_.sighting_window)
      s.recent.pop_front();
    if (!c.empty()) {
      // Evenly thinned returns: a median distance needs no more.
      const size_t keep = static_cast<size_t>(std::max(1, p_.detection.max_points_per_detection));
      std::vector<std::vector<Point2>> returns;
      for (const RobotCandidate& rc : c) {
        std::vector<Point2> pts;
        const size_t m = rc.points.size(), use = std::min(m, keep);
        for (size_t k = 0; k < use; ++k) pts.push_back(rc.points[k * m / use]);
        returns.push_back(std::move(pts));
      }
      s.recent.emplace_back(scan.stamp, std::move(returns));
    }
  }
  s.robot.add(scan.stamp, std::move(c));
  return e;
}

void MapSharing::setLocalMap(size_t i, LocalMap::ConstPtr map) {
  Sensor& s = sensors_.at(i);
  s.map = std::move(map);
  s.external_map = static_cast<bool>(s.map);
}

LocalMap::ConstPtr MapSharing::localMap(size_t i) const { return sensors_.at(i).map; }

Pose2 MapSharing::currentPose(const Sensor& s) const {
  if (s.status.finalized) return s.status.final_pose;
  if (s.status.has_live_pose) return s.status.live_pose;
  if (s.filter && s.status.placed())
    return s.status.estimate.mean;
  return s.status.config.initial_pose;
}

std::vector<RobotSighting> MapSharing::takeSightings(Sensor& s, double stamp) const {
  std::vector<RobotSighting> out;
  if (!p_.filter.sighting.enabled || trajectory_.size() < 2) return out;
  // A scan stamped t (the sensor's clock) was taken at robot time t - offset.
  const double clock = std::isfinite(s.status.clock_offset) ? s.status.clock_offset : 0.0;
  std::vector<const std::pair<double, std::vector<std::vector<Point2>>>*> due;
  for (const auto& r : s.recent)
    if (r.first > s.sighted_until && r.first >= stamp + clock - p_.sighting_window &&
        r.first <= stamp + clock)
      due.push_back(&r);
  s.sighted_until = std::max(s.sighted_until, stamp + clock);
  // Only where the robot was in the sensor's range (once placed): the candidates of the other
  // scans are people and cost every particle alike.
  const bool placed = s.filter && s.status.placed();
  const Pose2 at = currentPose(s);
  const double reach = s.range + p_.detection.footprint.radius();
  std::vector<RobotSighting> all;
  for (const auto* r : due) {
    RobotSighting sg;
    if (!trajectoryMotionAt(trajectory_, r->first - clock, sg.robot, sg.velocity,
                            p_.detection.max_trajectory_gap) ||
        (placed && std::hypot(sg.robot.x - at.x, sg.robot.y - at.y) > reach))
      continue;
    sg.candidates = r->second;
    all.push_back(std::move(sg));
  }
  const size_t n = std::min(all.size(), static_cast<size_t>(p_.max_sightings));
  for (size_t k = 0; k < n; ++k) out.push_back(std::move(all[k * all.size() / n]));
  return out;
}

void MapSharing::initFilter(Sensor& s, size_t index) {
  SensorPoseFilterParams fp = p_.filter;
  fp.seed = p_.filter.seed * 7919 + index;  // independent, deterministic per sensor
  s.filter = std::make_unique<SensorPoseFilter>(fp);
  const SensorConfig& c = s.status.config;
  if (c.has_initial_pose) {
    s.filter->initAround(c.initial_pose, c.sigma_xy, c.sigma_yaw);
  } else {
    s.filter->initGlobal({s.last_compare_robot.x, s.last_compare_robot.y}, s.range,
                         10 * fp.num_particles);
  }
}

std::vector<SharedSensor> MapSharing::termSensors() const {
  std::vector<SharedSensor> out;
  if (p_.mode == MapSharingMode::kNone) return out;
  for (const Sensor& s : sensors_) {
    if (!s.filter || s.status.estimate.accepted == 0 || !s.map) continue;
    SharedSensor sh;
    sh.id = s.status.config.id;
    sh.pose = s.status.estimate.best;  // the paper: the highest-likelihood particle of Fig. 5(1)
    sh.confidence = sensorConfidence(s.status.estimate.covariance, true, p_.confidence_sigma_ref);
    sh.map = s.map;
    sh.slope_term = p_.mode == MapSharingMode::kProposed;
    sh.range = s.range;
    out.push_back(sh);
  }
  return out;
}

std::vector<SharedSensor> MapSharing::sensorsForSlam(const Pose2& robot) const {
  return sensorsInRange(termSensors(), robot);
}

std::vector<size_t> MapSharing::onRobotScan(double stamp, const Pose2& robot,
                                            const std::vector<Point2>& scan_in_base) {
  std::vector<size_t> compared;
  if (!robot.isFinite()) return compared;
  if (trajectory_.empty() || stamp > trajectory_.back().first) {
    trajectory_.push_back({stamp, robot});
    if (trajectory_.size() > std::max<size_t>(2, p_.max_trajectory_poses)) {
      size_t k = 0;  // every second pose goes; the newest stays
      for (size_t j = (trajectory_.size() - 1) % 2; j < trajectory_.size(); j += 2)
        trajectory_[k++] = trajectory_[j];
      trajectory_.resize(k);
    }
  }
  if (scan_in_base.empty()) return compared;
  std::vector<Point2> world;
  for (size_t i = 0; i < sensors_.size(); ++i) {
    Sensor& s = sensors_[i];
    if (s.status.finalized) continue;
    // The monitoring area is anchored at the initial guess, as in the paper: anchoring it at
    // the moving estimate is a feedback loop (along a corridor the estimate follows the robot,
    // the robot stays "in range", the estimate slides further). A pose from the robot's
    // detections anchors it the same way.
    // The global search's modes anchor it around each of them.
    const auto near = [&robot, &s](const Pose2& a) {
      return std::hypot(robot.x - a.x, robot.y - a.y) <= s.range;
    };
    const std::vector<Pose2>& modes = s.status.search_modes;
    const bool in_area =
        s.status.robot_seeds > 0           ? near(s.status.robot_seed_pose)
        : s.status.config.has_initial_pose ? near(s.status.config.initial_pose)
        : !modes.empty()                   ? std::any_of(modes.begin(), modes.end(), near)
        : !s.filter                        ? true
                                           : near(currentPose(s));
    if (!in_area) continue;
    if (s.has_last && std::hypot(robot.x - s.last_compare_robot.x,
                                 robot.y - s.last_compare_robot.y) < p_.comparison_distance)
      continue;
    const auto map = s.map;
    if (!map) continue;  // not enough own scans yet
    s.has_last = true;
    s.last_compare_robot = robot;
    if (!s.filter) initFilter(s, i);
    if (world.empty()) transformPoints(robot, scan_in_base, world);
    const ComparisonRecord rec = s.filter->update(*map, world, stamp, takeSightings(s, stamp));
    s.status.estimate = s.filter->estimate();
    s.status.comparisons.push_back(rec);
    if (rec.accepted && rec.matched_cells > s.status.most_matched_cells) {
      s.status.most_matched_cells = rec.matched_cells;
      s.status.most_matched_pose = rec.mean;
    }
    if (s.stored.size() < p_.max_stored_scans) s.stored.push_back({stamp, robot, scan_in_base});
    if (rec.accepted && p_.final_refinement && p_.mode != MapSharingMode::kCountOnly) {
      // The live estimate: all stored scans at the robot poses of their time, jointly.
      const std::vector<Point2> all = storedScansInMap(s, [](const Sensor::Stored& st, Pose2& rp) {
        rp = st.robot;
        return true;
      });
      int matched = 0;
      s.status.live_pose = bestJointPose(s, *map, all, matched);
      s.status.has_live_pose = true;
      s.status.refined = false;  // a new estimate: the refinement's verdict is stale
    }
    compared.push_back(i);
  }
  return compared;
}

Pose2 MapSharing::bestJointPose(Sensor& s, const LocalMap& map, const std::vector<Point2>& world,
                                int& matched) const {
  AlignmentParams ap = p_.final_alignment;
  ap.min_inliers = std::max(ap.min_inliers, 50);
  std::vector<Pose2> candidates{s.status.estimate.mean};
  if (s.status.most_matched_cells >= 0) candidates.push_back(s.status.most_matched_pose);
  // Each candidate aligned and scored on its own thread; the best chosen in their order.
  std::vector<Pose2> aligned(candidates.size());
  std::vector<double> score(candidates.size());
  std::vector<int> points(candidates.size());
  parallelFor(candidates.size(), p_.filter.threads, [&](size_t k, int) {
    const Pose2& c = candidates[k];
    const AlignmentResult a = alignToLocalMap(map, world, c, ap);
    aligned[k] =
        a.updated && a.pose.isFinite() && std::hypot(a.pose.x - c.x, a.pose.y - c.y) < 0.5 ? a.pose
                                                                                           : c;
    std::vector<Point2> local;
    transformPoints(aligned[k].inverse(), world, local);
    const CorrespondenceResult cr =
        countCorrespondences(map, local, p_.filter.comparison.correspondence);
    score[k] = correspondenceScore(cr, world.size(), p_.filter.comparison.conflict_weight);
    points[k] = cr.matched_points;
  });
  double best_score = -std::numeric_limits<double>::max();
  Pose2 best = s.status.estimate.mean;
  for (size_t k = 0; k < candidates.size(); ++k)
    if (score[k] > best_score) {
      best_score = score[k];
      best = aligned[k];
      matched = points[k];
    }
  return best;
}

std::vector<Point2> MapSharing::storedScansInMap(
    const Sensor& s, const std::function<bool(const Sensor::Stored&, Pose2&)>& pose_of) const {
  std::vector<Point2> world, tmp;
  for (const auto& st : s.stored) {
    Pose2 rp;
    if (!pose_of(st, rp)) continue;
    transformPoints(rp, st.scan_in_base, tmp);
    world.insert(world.end(), tmp.begin(), tmp.end());
  }
  return world;
}

void MapSharing::reevaluate(const std::function<bool(double, Pose2&)>& pose_at) {
  if (!p_.final_refinement || p_.mode == MapSharingMode::kCountOnly) return;
  for (Sensor& s : sensors_) {
    if (!s.filter || s.status.estimate.accepted == 0 || !s.map || s.status.finalized) continue;
    // All the robot scans that fell in the monitoring area, placed by the trajectory, aligned
    // jointly with the local map from two candidates: the filter's mean and the estimate at the
    // comparison with the most matched cells (the paper's estimator). The candidate whose
    // alignment scores best over all scans wins.
    const std::vector<Point2> world = storedScansInMap(
        s, [&pose_at](const Sensor::Stored& st, Pose2& rp) { return pose_at(st.stamp, rp); });
    if (world.empty()) continue;
    int matched = 0;
    s.status.live_pose = bestJointPose(s, *s.map, world, matched);
    s.status.refined = false;
    s.status.has_live_pose = true;
    s.status.estimate.matched_cells = matched;
  }
}

void MapSharing::seedFromRobot(size_t i, const Pose2& pose, double sigma_xy, double sigma_yaw,
                               double stamp) {
  Sensor& s = sensors_.at(i);
  if (s.status.finalized) return;
  restart(s, i, {pose}, sigma_xy, sigma_yaw);
  ++s.status.robot_seeds;
  s.status.robot_seed_pose = pose;
  s.status.robot_seed_stamp = stamp;
  s.status.search_modes.clear();  // the detections place it: the search's modes no longer
}

void MapSharing::seedFromSearch(size_t i, const std::vector<Pose2>& modes, double sigma_xy,
                                double sigma_yaw) {
  Sensor& s = sensors_.at(i);
  if (s.status.finalized) return;
  restart(s, i, modes, sigma_xy, sigma_yaw);  // throws on no mode or a non-finite one
  ++s.status.search_seeds;
  s.status.search_modes = modes;
}

void MapSharing::restart(Sensor& s, size_t i, const std::vector<Pose2>& modes, double sigma_xy,
                         double sigma_yaw) {
  if (!s.filter) initFilter(s, i);
  s.filter->reseed(modes, sigma_xy, sigma_yaw);
  s.status.estimate = s.filter->estimate();
  // The robot scans kept for the live and final alignments were taken where the pose being
  // replaced put the monitoring area: those out of range of every new mode are not the
  // sensor's surroundings (measured: a sensor found by the search, 0.07 m off, was pulled 0.27 m
  // off by them while mapping).
  const auto out_of_range = [&modes, &s](const Sensor::Stored& st) {
    return std::none_of(modes.begin(), modes.end(), [&st, &s](const Pose2& m) {
      return std::hypot(st.robot.x - m.x, st.robot.y - m.y) <= s.range;
    });
  };
  s.stored.erase(std::remove_if(s.stored.begin(), s.stored.end(), out_of_range), s.stored.end());
  s.status.has_live_pose = false;
  s.status.refined = false;
  s.status.most_matched_cells = -1;
}

void MapSharing::finalize(const std::function<bool(double, Pose2&)>& pose_at) {
  reevaluate(pose_at);
  for (Sensor& s : sensors_) {
    if (!s.filter || !s.status.placed() || s.status.finalized) continue;
    s.status.final_pose = currentPose(s);
    s.status.finalized = true;
  }
}

std::vector<std::pair<double, const std::vector<Point2>*>> MapSharing::storedScans(size_t i) const {
  std::vector<std::pair<double, const std::vector<Point2>*>> out;
  for (const auto& st : sensors_.at(i).stored) out.push_back({st.stamp, &st.scan_in_base});
  return out;
}

Calibration MapSharing::calibration(const std::string& frame_id) const {
  Calibration c;
  c.frame_id = frame_id;
  for (const Sensor& s : sensors_) {
    CalibrationEntry e;
    e.id = s.status.config.id;
    e.frame = s.status.config.frame;
    // Seen: compared by its filter, or placed by the refinement (e.g. from its detections of
    // the robot alone, with no static structure shared with the robot's scans).
    const bool seen = (s.filter && s.status.placed()) || s.status.refined;
    e.pose = seen ? currentPose(s) : s.status.config.initial_pose;
    e.covariance = seen ? s.status.estimate.covariance : Eigen::Matrix3d::Zero();
    if (!seen) {
      const double sx = s.status.config.sigma_xy, sy = s.status.config.sigma_yaw;
      e.covariance.diagonal() << sx * sx, sx * sx, sy * sy;
    }
    e.matched_cells = seen ? s.status.estimate.matched_cells : 0;
    e.slope_diff_deg = seen && std::isfinite(s.status.estimate.slope_diff)
                           ? rad2deg(s.status.estimate.slope_diff)
                           : std::numeric_limits<double>::quiet_NaN();
    e.state = seen ? s.status.estimate.state : SensorState::kUnseen;
    if (seen && s.status.refined) {
      e.covariance = s.status.refined_covariance;
      e.state = s.status.refined_state;
      e.clock_offset = s.status.clock_offset;
    }
    c.sensors.push_back(e);
  }
  return c;
}

void MapSharing::applyRefinement(size_t i, const Pose2& pose, const Eigen::Matrix3d& covariance,
                                 SensorState state, double clock_offset) {
  SensorStatus& st = sensors_.at(i).status;
  st.clock_offset = clock_offset;
  st.final_pose = st.live_pose = pose;
  st.has_live_pose = true;
  st.refined = true;
  st.refined_covariance = covariance;
  st.refined_state = state;
}

void MapSharing::resetSensor(size_t i) {
  Sensor& s = sensors_.at(i);
  s.filter.reset();
  s.has_last = false;
  s.stored.clear();
  s.status.comparisons.clear();
  s.status.finalized = false;
  s.status.refined = false;
  s.status.has_live_pose = false;
  s.status.most_matched_cells = -1;
  s.status.robot_seeds = 0;
  s.status.search_seeds = 0;
  s.status.search_modes.clear();
  s.status.estimate = SensorPoseEstimate{};
  s.status.estimate.mean = s.status.estimate.best = s.status.config.initial_pose;
  s.status.estimate.slope_diff = std::numeric_limits<double>::quiet_NaN();
}

}  // namespace ispace_mapshare
