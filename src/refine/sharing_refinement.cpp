#include "ispace_mapshare/refine/sharing_refinement.h"

#include <map>

namespace ispace_mapshare {

void KeyframeRecorder::add(double stamp, const Pose2& odom, const std::vector<Point2>& scan_in_base) {
  RefineKeyframe k;
  k.stamp = stamp;
  k.odom = odom;
  k.scan = scan_in_base;
  kfs_.push_back(std::move(k));
}

SharingRefinement refineSharing(MapSharing& sharing, const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<std::pair<double, Pose2>>& traj,
                                const JointRefineParams& p, bool also_without_sensors) {
  SharingRefinement out;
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
  const Calibration cal = sharing.calibration();
  std::vector<RefineSensor> sensors;
  for (size_t i = 0; i < sharing.size(); ++i) {
    const SensorStatus& st = sharing.status(i);
    const auto map = sharing.localMap(i);
    if (!map || st.estimate.accepted == 0) continue;
    RefineSensor s;
    s.id = st.config.id;
    s.pose = cal.sensors[i].pose;
    s.map = map;
    s.range = sharing.monitoringRange(i);
    sensors.push_back(s);
    out.sensor_index.push_back(i);
  }
  out.result = refineJointly(kfs, sensors, p);
  if (!out.result.ok) {
    out.skipped = out.result.message;
    out.trajectory = traj;
    return out;
  }
  out.ran = true;
  out.trajectory = correctTrajectory(traj, out.kf_stamps, out.kf_before, out.result.keyframes);
  for (size_t k = 0; k < sensors.size(); ++k) {
    const RefinedSensor& r = out.result.sensors[k];
    if (!r.refined) {  // nothing corresponds; the sensor's free space says it is wrong
      if (!r.consistent && static_cast<int>(r.conflicts) >= p.min_sensor_points)
        sharing.applyRefinement(out.sensor_index[k], r.before, cal.sensors[out.sensor_index[k]].covariance,
                                SensorState::kInconsistent);
      continue;
    }
    const SensorState st = !r.consistent   ? SensorState::kInconsistent
                           : !r.observable ? SensorState::kUnobservable
                                           : SensorState::kConverged;
    sharing.applyRefinement(out.sensor_index[k], r.pose, r.covariance, st);
  }
  // With joint_rounds = 0 the sensors do not move the path: "without" is the same solution.
  if (also_without_sensors && !sensors.empty() && p.joint_rounds > 0) {
    JointRefineParams q = p;
    q.use_sensors = false;
    out.without_sensors = refineJointly(kfs, {}, q);
    out.has_without = out.without_sensors.ok;
    if (out.has_without)
      out.trajectory_without =
          correctTrajectory(traj, out.kf_stamps, out.kf_before, out.without_sensors.keyframes);
  }
  return out;
}

}  // namespace ispace_mapshare
