#include "ispace_mapshare/refine/scan_localisation.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "detail.h"
#include "ispace_mapshare/core/normal_equations.h"
#include "ispace_mapshare/core/parallel.h"
#include "ispace_mapshare/refine/point_batch.h"
#include "scan_target.h"

namespace ispace_mapshare {

namespace {

using refine_detail::ScanTarget;

/** (m) The widest correspondence gate: the prior is within centimetres. Measured on
 * freiburg-079, whose odometry is the worst: 0.08 m gave 1.02 deg of local relations, 0.15 m
 * 0.97 deg; 0.3 m only cost time. */
constexpr double kMaxGate = 0.15;
/** A scan with fewer of its points matched in both keyframes keeps the odometry's pose.
 * Measured on freiburg-079 (SICK, 180 deg): half its scans match 0.54 or more, one in six below
 * 0.40; at 0.40, 2604 of 3089 were localised and its local relations were 0.058 m / 0.98 deg,
 * at 0.25 2993 and 0.057 m / 0.93 deg, at 0.15 no better than 0.25 (seed 3: 0.060 / 1.11). */
constexpr double kMinMatched = 0.25;

/** A target point and the normal of its line, in the map frame. */
struct MapCorrespondence {
  Point2 p;  ///< the scan's point, base_link
  Point2 m, n;
};

/** The scan \a src at \a x (map frame) against \a targets at their \a poses: per gate, the
 * correspondences found once, then Gauss-Newton steps (each correspondence Cauchy-weighted, as
 * in the joint refinement) with the prior \a prior (std-devs \a sxy, \a syaw). Returns whether
 * at least kMinMatched of the sources corresponded, in every target, at the last gate;
 * \a x is the result. */
bool localise(const TimedScan& src, const std::vector<const ScanTarget*>& targets,
              const std::vector<Pose2>& poses, const Pose2& prior, double sxy, double syaw,
              const JointRefineParams& p, Pose2& x) {
  std::vector<MapCorrespondence> corr, found(targets.size());  // found: one source's, per target
  size_t matched = 0;  // source points with a correspondence in every target
  x = prior;
  for (const double gate : p.gates) {
    const double scale = std::max(2.0, gate / (2.0 * p.point_sigma));
    const double a2 = scale * scale;
    corr.clear();
    // The scan at x in each target's frame, and each target in the map frame.
    struct Frame {
      Transform2 to_target, to_map;
    };
    std::vector<Frame> frames;
    const double cos_max = std::cos(p.max_normal_angle);
    for (const Pose2& tp : poses)
      frames.push_back({Transform2(tp.inverse().compose(x)), Transform2(tp)});
    // Each source point against every target: a point of the static world is seen by both
    // keyframes around the scan, on one surface (their two points on each other's lines within
    // `agree`). A person walking with the robot is not: matched to the nearer keyframe's view of
    // them, their points had dragged the scans between two keyframes along with them (measured,
    // a random building: 41 of 2411 poses 5-15 cm off, the offset growing scan by scan).
    const double agree = std::min(gate, 2.0 * p.point_sigma);
    matched = 0;
    for (const std::array<float, 4>& sp : src.sources) {
      const Point2 ps{sp[0], sp[1]}, ns{sp[2], sp[3]};
      bool all = true;
      for (size_t t = 0; t < targets.size(); ++t) {
        const Transform2& f = frames[t].to_target;
        const Point2 qt = f.transform(ps);
        const ScanTarget& target = *targets[t];
        const int m = target.nearest(qt, gate);
        if (m < 0) {
          all = false;
          break;
        }
        const Point2& tm = target.points[static_cast<size_t>(m)];
        const Point2& tn = target.normals[static_cast<size_t>(m)];
        if (!sameSurface(qt, f.rotate(ns), {f.x, f.y}, tm, tn, {0, 0}, cos_max)) {
          all = false;
          break;
        }
        const Transform2& g = frames[t].to_map;
        found[t] = {ps, g.transform(tm), g.rotate(tn)};
      }
      for (size_t t = 1; t < targets.size() && all; ++t) {
        const MapCorrespondence &u = found[0], &v = found[t];
        all = std::abs(u.n.x * (v.m.x - u.m.x) + u.n.y * (v.m.y - u.m.y)) <= agree &&
              std::abs(v.n.x * (u.m.x - v.m.x) + v.n.y * (u.m.y - v.m.y)) <= agree &&
              u.n.x * v.n.x + u.n.y * v.n.y >= cos_max;
      }
      if (!all) continue;
      ++matched;
      corr.insert(corr.end(), found.begin(), found.end());
    }
    if (corr.size() < 3) return false;
    for (int it = 0; it < 10; ++it) {
      NormalEquations3 eq;
      const double c = std::cos(x.yaw), s = std::sin(x.yaw);
      const double w_pt = 1.0 / (p.point_sigma * p.point_sigma);
      for (const MapCorrespondence& k : corr) {
        const Point2 q{c * k.p.x - s * k.p.y + x.x, s * k.p.x + c * k.p.y + x.y};
        const double r = k.n.x * (q.x - k.m.x) + k.n.y * (q.y - k.m.y);
        const Eigen::Vector3d j(k.n.x, k.n.y,
                                k.n.x * (-s * k.p.x - c * k.p.y) + k.n.y * (c * k.p.x - s * k.p.y));
        const double w = w_pt / (1.0 + r * r * w_pt / a2);  // Cauchy on the whitened residual
        eq.addWeightedResidual(w, j, r);
      }
      const Eigen::Vector3d e(x.x - prior.x, x.y - prior.y, wrapAngle(x.yaw - prior.yaw));
      const Eigen::Vector3d wp(1.0 / (sxy * sxy), 1.0 / (sxy * sxy), 1.0 / (syaw * syaw));
      Eigen::Matrix3d h = eq.H();
      h += wp.asDiagonal();
      const Eigen::Vector3d g = eq.g() + wp.cwiseProduct(e);
      const Eigen::Vector3d dx = h.ldlt().solve(-g);
      if (!dx.allFinite()) return false;
      x = {x.x + dx(0), x.y + dx(1), wrapAngle(x.yaw + dx(2))};
      if (std::hypot(dx(0), dx(1)) < 1e-4 && std::abs(dx(2)) < 1e-4) break;
    }
  }
  return static_cast<double>(matched) >= kMinMatched * static_cast<double>(src.sources.size());
}

}  // namespace

TimedScan TimedScan::of(double stamp, const std::vector<Point2>& points,
                        const JointRefineParams& p) {
  JointRefineParams q = p;
  q.points_per_scan = 2 * p.points_per_scan;
  ScanTarget t;
  t.buildSources(points, q);
  TimedScan out;
  out.stamp = stamp;
  out.sources.reserve(t.sources.size());
  for (const size_t k : t.sources)
    out.sources.push_back({static_cast<float>(t.points[k].x), static_cast<float>(t.points[k].y),
                           static_cast<float>(t.normals[k].x),
                           static_cast<float>(t.normals[k].y)});
  return out;
}

std::vector<std::pair<double, Pose2>> localiseScans(
    const std::vector<std::pair<double, Pose2>>& traj, const std::vector<RefineKeyframe>& keyframes,
    const std::vector<Pose2>& kf_before, const std::vector<Pose2>& kf_after,
    const std::vector<TimedScan>& scans, const JointRefineParams& p,
    ScanLocalisationCounts* counts, const KeyframeTargets* given) {
  const auto t0 = std::chrono::steady_clock::now();
  if (kf_before.size() != keyframes.size() || kf_after.size() != keyframes.size())
    throw std::invalid_argument("localiseScans: " + std::to_string(keyframes.size()) +
                                " keyframes but " + std::to_string(kf_before.size()) + " and " +
                                std::to_string(kf_after.size()) + " poses");
  if (!(p.localise_prior_scale > 0.0) || !std::isfinite(p.localise_prior_scale))
    throw std::invalid_argument("localiseScans: localise_prior_scale must be finite and > 0");
  std::vector<double> kf_stamps;
  for (const RefineKeyframe& k : keyframes) kf_stamps.push_back(k.stamp);
  std::vector<std::pair<double, Pose2>> out =
      correctTrajectory(traj, kf_stamps, kf_before, kf_after);
  JointRefineParams q = p;
  // The refinement's gates from kMaxGate down (none of them: kMaxGate alone).
  q.gates.clear();
  for (const double g : p.gates)
    if (g <= kMaxGate) q.gates.push_back(g);
  if (q.gates.empty()) q.gates.push_back(kMaxGate);
  // The poses to localise: strictly between two keyframes, with their scan.
  struct Job {
    size_t pose, scan, before;
  };
  std::vector<Job> jobs;
  for (size_t i = 0, s = 0; i < traj.size(); ++i) {
    const double t = traj[i].first;
    const auto it = std::upper_bound(kf_stamps.begin(), kf_stamps.end(), t);
    if (it == kf_stamps.begin() || it == kf_stamps.end() || *(it - 1) == t) continue;
    while (s < scans.size() && scans[s].stamp < t) ++s;
    if (s == scans.size() || scans[s].stamp != t || scans[s].sources.empty()) continue;
    jobs.push_back({i, s, static_cast<size_t>(it - kf_stamps.begin()) - 1});
  }
  // The keyframes' targets: those given, or built here (KeyframeTargets, on the threads).
  std::optional<KeyframeTargets> built;
  if (given)
    given->check(keyframes, p, "localiseScans");
  else
    given = &built.emplace(keyframes, p);
  const KeyframeTargets& targets = *given;
  std::vector<char> ok(jobs.size(), 0);
  std::vector<Pose2> found(jobs.size());
  parallelFor(jobs.size(), p.threads, [&](size_t n, int) {
    const Job& j = jobs[n];
    // The prior: the odometry from the keyframe before (the SLAM's path between keyframes),
    // moved with it. Not the two keyframes' corrections blended: the SLAM's pose at the keyframe
    // after can jump from its odometry (a resampling, the proposal's match), and that
    // keyframe's correction applied to the poses before it moved them by the jump (measured, a
    // random building: 18 cm along a corridor, where the scans could not pull them back).
    const Pose2& prior = out[j.pose].second;
    const Pose2 da = kf_before[j.before].inverse().compose(traj[j.pose].second);
    const double lin = std::hypot(da.x, da.y), ang = std::abs(da.yaw);
    const double sxy = p.localise_prior_scale *
                       refine_detail::odomStd(p.odom_a1, p.odom_a2, lin, ang, p.odom_min_std_xy);
    const double syaw = p.localise_prior_scale *
                        refine_detail::odomStd(p.odom_a3, p.odom_a4, lin, ang, p.odom_min_std_yaw);
    ok[n] = localise(scans[j.scan], {&targets[j.before], &targets[j.before + 1]},
                     {kf_after[j.before], kf_after[j.before + 1]}, prior, sxy, syaw, q, found[n]);
  });
  size_t localised = 0;
  for (size_t n = 0; n < jobs.size(); ++n)
    if (ok[n]) {
      out[jobs[n].pose].second = found[n];
      ++localised;
    }
  if (counts) {
    counts->between = jobs.size();
    counts->localised = localised;
    counts->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return out;
}

}  // namespace ispace_mapshare
