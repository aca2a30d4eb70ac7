#include "ispace_mapshare/refine/robot_target.h"

#include "detail.h"
#include "ispace_mapshare/refine/point_batch.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>

namespace ispace_mapshare {

bool robotUnseen(const RobotTargetFit& v, const RobotDetectionParams& p) {
  const int n = static_cast<int>(v.in_view_scans);
  return (n >= p.min_unseen_scans && v.coverage < p.unseen_coverage) ||
         (2 * n >= p.min_unseen_scans && v.coverage == 0.0);
}

RobotVisible lineOfSight(const std::shared_ptr<const LocalMap>& map, double body_radius) {
  if (!map) return {};
  return [map, body_radius](const Point2& q) { return inLineOfSight(*map, q, body_radius); };
}

namespace {

using refine_detail::evenly;

/** The centre a candidate's returns suggest: its centroid pushed away from the sensor (the
 * sensor sees the robot's near faces only). */
Point2 candidateCentre(const RobotCandidate& c, double bias) {
  const double r = std::hypot(c.centroid.x, c.centroid.y);
  if (r < 1e-9) return c.centroid;
  return {c.centroid.x * (1.0 + bias / r), c.centroid.y * (1.0 + bias / r)};
}

struct Hypothesis {
  Pose2 pose;
  double dt = 0.0;
  size_t inliers = 0;
  double cost = 1e300;
};

/** \brief One round of a fit: the footprint costs of the detections (pose s = x(0..2), clock
 * offset x(3) added to the round's) and a weak prior on the total offset, x(3) bounded, solved
 * by Levenberg-Marquardt on the four scalars. Ceres' solver had done it: a problem of four
 * parameters solved a few hundred times per run, half of it Ceres' own machinery (callgrind, the
 * paper scenario: 1.6 G instructions, 7 M per solve). The same steps as its trust region
 * (Marquardt's scaling, its radius updates and tolerances), without its problem set-up. */
struct FitProblem {
  std::vector<std::unique_ptr<FootprintBatchCost>> costs;
  double clock_base = 0.0, clock_w = 0.0;  ///< the prior: (x(3) + base) * w
  double lo = 0.0, hi = 0.0;               ///< x(3)'s bounds
  bool fix_clock = false;                  ///< x(3) held

  /** Half the sum of squares at \a x; with \a h, J^T J, and with \a g, J^T r, over the free
   * scalars (x(3) held: its row and column 0); with \a r every residual. */
  double evaluate(const Eigen::Vector4d& x, Eigen::Matrix4d* h = nullptr,
                  Eigen::Vector4d* g = nullptr, std::vector<double>* r = nullptr) const {
    const double s[3] = {x(0), x(1), x(2)}, dt = x(3);
    const double* params[2] = {s, &dt};
    if (h) h->setZero();
    if (g) g->setZero();
    if (r) r->clear();
    double cost = 0.0;
    std::vector<double> res, js, jt;
    for (const auto& c : costs) {
      const size_t n = static_cast<size_t>(c->num_residuals());
      res.resize(n);
      js.resize(3 * n);
      jt.resize(n);
      double* jac[2] = {js.data(), jt.data()};
      c->Evaluate(params, res.data(), h || g ? jac : nullptr);
      for (size_t k = 0; k < n; ++k) {
        cost += 0.5 * res[k] * res[k];
        if (r) r->push_back(res[k]);
        if (!h && !g) continue;
        const Eigen::Vector4d row(js[3 * k], js[3 * k + 1], js[3 * k + 2],
                                  fix_clock ? 0.0 : jt[k]);
        if (h) *h += row * row.transpose();
        if (g) *g += row * res[k];
      }
    }
    const double prior = (dt + clock_base) * clock_w;
    if (r) r->push_back(prior);
    if (!fix_clock) {
      cost += 0.5 * prior * prior;
      if (h) (*h)(3, 3) += clock_w * clock_w;
      if (g) (*g)(3) += clock_w * prior;
    }
    return cost;
  }

  /** Levenberg-Marquardt from \a x, at most \a iterations steps: the damping as Ceres'
   * (radius 1e4, the diagonal of J^T J clamped to [1e-6, 1e32]), its step acceptance (relative
   * decrease > 1e-3) and radius updates, its function (1e-6), gradient (1e-10) and parameter
   * (1e-8) tolerances; x(3) kept within its bounds (the step projected onto them). */
  void minimise(Eigen::Vector4d& x, int iterations) const {
    const int n = fix_clock ? 3 : 4;
    x(3) = std::clamp(x(3), lo, hi);
    Eigen::Matrix4d h;
    Eigen::Vector4d g;
    double cost = evaluate(x, &h, &g);
    double radius = 1e4, decrease = 2.0;
    for (int it = 0; it < iterations; ++it) {
      // The gradient projected onto the bounds: a step along it that the bounds stop is none.
      Eigen::Vector4d projected = -g;
      if (!fix_clock) projected(3) = std::clamp(x(3) - g(3), lo, hi) - x(3);
      if (projected.head(n).lpNorm<Eigen::Infinity>() <= 1e-10) return;
      Eigen::Matrix4d a = h;
      for (int i = 0; i < n; ++i) a(i, i) += std::clamp(h(i, i), 1e-6, 1e32) / radius;
      if (fix_clock) a(3, 3) = 1.0;  // (its row, column and gradient are 0: no step)
      Eigen::Vector4d step = a.ldlt().solve(-g);
      if (!step.allFinite()) return;
      Eigen::Vector4d candidate = x + step;
      candidate(3) = std::clamp(candidate(3), lo, hi);
      step = candidate - x;
      if (step.head(n).norm() <= 1e-8 * (x.head(n).norm() + 1e-8)) return;
      const double model = -g.dot(step) - 0.5 * step.dot(h * step);  // predicted decrease
      const double next = evaluate(candidate);
      const double actual = cost - next;
      const double rho = model > 0.0 ? actual / model : -1.0;
      if (rho > 1e-3 && std::isfinite(next)) {
        x = candidate;
        const double before = cost;
        cost = evaluate(x, &h, &g);
        radius /= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
        radius = std::min(radius, 1e16);
        decrease = 2.0;
        if (std::abs(before - cost) <= 1e-6 * before) return;
      } else {
        radius /= decrease;
        decrease *= 2.0;
        if (radius < 1e-32) return;
      }
    }
  }

  /** The clock offset's std-dev at \a x from the residuals' information (pose and offset
   * jointly): their variance (about 4 parameters) times the offset's term of its inverse. */
  double clockStd(const Eigen::Vector4d& x) const {
    Eigen::Matrix4d h;
    std::vector<double> r;
    evaluate(x, &h, nullptr, &r);
    double ss = 0;
    for (double v : r) ss += v * v;
    const double unit = std::max(1e-4, ss / std::max(1.0, static_cast<double>(r.size()) - 4.0));
    const Eigen::FullPivLU<Eigen::Matrix4d> lu(h);
    if (lu.rank() < 4) return 1e6;
    return std::sqrt(std::max(0.0, unit * lu.inverse()(3, 3)));
  }
};

class Fitter {
 public:
  Fitter(const std::vector<RobotCandidate>& c, const RobotMotionAt& motion,
         const RobotDetectionParams& p, const RobotVisible& visible,
         const std::vector<double>& scan_stamps)
      : cands_(c), motion_(motion), p_(p), visible_(visible), scan_stamps_(scan_stamps) {
    // From 0 outwards: of offsets that fit equally, the smallest is kept.
    dts_.push_back(0.0);
    const double step = std::max(1e-3, p.clock_step);
    for (double dt = step; dt <= p.max_clock_offset + 1e-9; dt += step) {
      dts_.push_back(dt);
      dts_.push_back(-dt);
    }
    positions_.resize(dts_.size());
    const double bias = 0.7 * p.footprint.radius();
    for (const RobotCandidate& k : cands_) {
      centres_.push_back(candidateCentre(k, bias));
      double r2 = 0.0;
      for (const Point2& q : k.points) r2 = std::max(r2, dist2(q, k.centroid));
      reach_.push_back(std::sqrt(r2));
    }
  }

  struct Positions {
    std::vector<Point2> r;
    std::vector<char> ok;  ///< per candidate, on the trajectory; empty: not computed yet
  };

  /** Robot positions at every candidate's stamp + dt (ok false: not on the trajectory). Those of
   * the offsets' grid are kept: the clock search and the RANSAC search walk the same grid. */
  const Positions& positions(double dt) const {
    const auto grid = std::find(dts_.begin(), dts_.end(), dt);
    const bool kept = grid != dts_.end();
    Positions& out = kept ? positions_[grid - dts_.begin()] : off_grid_;
    if (kept && !out.ok.empty()) return out;
    out.r.assign(cands_.size(), Point2{});
    out.ok.assign(cands_.size(), 0);
    for (size_t k = 0; k < cands_.size(); ++k) {
      Pose2 pose;
      if (!motion_(cands_[k].stamp + dt, pose, nullptr)) continue;
      out.r[k] = {pose.x, pose.y};
      out.ok[k] = 1;
    }
    return out;
  }

  Hypothesis score(const Pose2& s, double dt, const std::vector<size_t>& idx,
                   const std::vector<Point2>& r, const std::vector<char>& ok) const {
    Hypothesis h;
    h.pose = s;
    h.dt = dt;
    h.cost = 0.0;
    const double g2 = p_.inlier_distance * p_.inlier_distance;
    const double c = std::cos(s.yaw), sn = std::sin(s.yaw);  // s.transform's, once
    for (size_t k : idx) {
      if (!ok[k]) continue;
      const Point2& q = centres_[k];
      const double d = dist2({s.x + c * q.x - sn * q.y, s.y + sn * q.x + c * q.y}, r[k]);
      h.cost += std::min(d, g2);
      h.inliers += d < g2;
    }
    return h;
  }

  static bool better(const Hypothesis& a, const Hypothesis& b) {
    return a.inliers != b.inliers ? a.inliers > b.inliers : a.cost < b.cost;
  }

  /** The clock offset that best fits a known pose. */
  Hypothesis searchClock(const Pose2& s) const {
    Hypothesis best;
    const std::vector<size_t> idx = evenly(cands_.size(), 1500);
    for (double dt : dts_) {
      const Positions& at = positions(dt);
      const Hypothesis h = score(s, dt, idx, at.r, at.ok);
      if (better(h, best)) best = h;
    }
    return best;
  }

  /** RANSAC over centroid <-> robot pairs, for every clock offset of the grid: the best
   * hypotheses that differ (a pose more than the inlier distance or 5 deg apart), best first,
   * at most \a keep, each polished by least squares on its inliers. */
  std::vector<Hypothesis> search(size_t keep) const {
    std::vector<Hypothesis> best;
    const std::vector<size_t> idx = evenly(cands_.size(), 600);
    if (idx.size() < 2) return best;
    std::mt19937_64 rng(12345);
    std::uniform_int_distribution<size_t> pick(0, idx.size() - 1);
    const double min_sep2 = 0.25 * p_.min_spread * p_.min_spread;
    const auto offer = [&](const Hypothesis& h) {
      for (Hypothesis& b : best)
        if (std::hypot(h.pose.x - b.pose.x, h.pose.y - b.pose.y) < p_.inlier_distance &&
            std::abs(wrapAngle(h.pose.yaw - b.pose.yaw)) < deg2rad(5.0)) {
          if (better(h, b)) b = h;
          std::sort(best.begin(), best.end(), better);
          return;
        }
      best.push_back(h);
      std::sort(best.begin(), best.end(), better);
      if (best.size() > keep) best.pop_back();
    };
    for (double dt : dts_) {
      const Positions& at = positions(dt);
      const std::vector<Point2>& r = at.r;
      const std::vector<char>& ok = at.ok;
      for (int it = 0; it < p_.ransac_iterations; ++it) {
        const size_t i = idx[pick(rng)], j = idx[pick(rng)];
        if (!ok[i] || !ok[j] || cands_[i].stamp == cands_[j].stamp) continue;
        const double dr = std::sqrt(dist2(r[i], r[j])), dc = std::sqrt(dist2(centres_[i], centres_[j]));
        if (dr * dr < min_sep2 || std::abs(dr - dc) > p_.inlier_distance) continue;
        const Hypothesis h = score(rigidFit({centres_[i], centres_[j]}, {r[i], r[j]}), dt, idx, r, ok);
        if (h.inliers >= 2) offer(h);
      }
    }
    // Least squares on the inliers of each.
    const double g2 = p_.inlier_distance * p_.inlier_distance;
    for (Hypothesis& b : best) {
      const Positions& at = positions(b.dt);
      const std::vector<Point2>& r = at.r;
      const std::vector<char>& ok = at.ok;
      std::vector<Point2> a, c;
      for (size_t k : idx)
        if (ok[k] && dist2(b.pose.transform(centres_[k]), r[k]) < g2)
          a.push_back(centres_[k]), c.push_back(r[k]);
      if (a.size() < 2) continue;
      const Hypothesis h = score(rigidFit(a, c), b.dt, idx, r, ok);
      if (!better(b, h)) b = h;
    }
    std::sort(best.begin(), best.end(), better);
    return best;
  }

  /** The hypothesis after the widest round of solve only (the clock free): where a start is
   * headed, at a twelfth of refine's cost; its inliers are the candidates on the footprint
   * within that round's gate there. */
  Hypothesis probe(Hypothesis h) const {
    RobotTargetFit unused;
    solve(h, unused, false, true);
    const auto held = observations(h.dt);
    h.inliers = 0;
    for (const RobotObservation& o : *held) h.inliers += onFootprint(o, h.pose, kWidestGate);
    return h;
  }

  /** The hypothesis refined on the footprint residuals (solve), the clock held at 0 when the
   * motion cannot tell it (clockObservable); fills the fit. */
  void refine(Hypothesis h, RobotTargetFit& fit) const {
    const Hypothesis start = h;
    solve(h, fit, false);
    fit.clock_observable = clockObservable(h, fit.velocity);
    if (fit.clock_observable) {
      // A synced clock is the default: the offset found is kept only when it explains the
      // detections clearly better than 0 does. Mostly one way along a corridor, a shift along it
      // traded for an offset fits about as well (measured: 0.23 s and 0.09 m along with the same
      // 255 detections, where the clock held at 0 gives 0.005 m).
      evaluate(h, fit);
      Hypothesis z = start;
      z.dt = 0.0;
      RobotTargetFit f0;
      solve(z, f0, true);
      evaluate(z, f0);
      if (static_cast<double>(f0.detections) < kSameDetections * static_cast<double>(fit.detections) ||
          f0.rms > kSameRms * fit.rms)
        return;  // the offset found is kept; the fit holds its figures already
      // The clock held at 0 (z, solved so already). The detections tell the clock here (0
      // explains them as well as the offset found): no assumed clock error goes into the
      // covariance along the motion (a zero velocity). Measured with the mean velocity kept
      // instead: on the fixed-sensor logs 5 sensors flagged unobservable (the two looked at:
      // 0.012 and 0.017 m off in the map around them, a std-dev of 0.07 m along the motion).
      fit.clock_observable = false;
      fit.velocity = {0.0, 0.0};
      h = z;
    } else {
      // The clock held at 0; the pose slides along the pass to it.
      h.dt = 0.0;
      solve(h, fit, true);
    }
    fit.clock_offset_std = 0.0;
    evaluate(h, fit);
  }
  static constexpr double kSameDetections = 0.97, kSameRms = 1.1;
  static constexpr double kWidestGate = 0.3;  ///< solve's first round (m)

  /** Whether observation \a o is a detection for the sensor at \a sensor: a candidate whose
   * returns lie on the robot's outline within \a gate (their median distance). */
  bool onFootprint(const RobotObservation& o, const Pose2& sensor, double gate) const {
    if (!o.candidate) return false;
    // Every return is within reach_[k] of the centroid and the outline within the footprint's
    // radius of the robot: a centroid farther than both and the gate has no return within it.
    const Point2 c = sensor.transform(o.candidate->centroid);
    const double far = p_.footprint.radius() + gate + reach_[o.candidate - cands_.data()];
    if (dist2(c, {o.robot.x, o.robot.y}) > far * far) return false;
    return footprintMedianDistance(o.candidate->points, o.robot, o.velocity, sensor,
                                                  0.0, p_.footprint) < gate;
  }

  /** Whether the robot's motion over the hypothesis' detections tells a clock offset from a
   * shift along its path: an offset d moves each detection by its velocity times d, a shift
   * moves them all alike, so only the velocities' spread about their mean tells them apart (a
   * turn counts as its rate times the footprint's radius). The velocities are the trajectory's
   * over +-0.25 s (trajectoryMotionAt, in the map frame here): the path's pose-to-pose jitter is
   * no speed change.
   * \a velocity: the mean. */
  bool clockObservable(const Hypothesis& h, Point2& velocity) const {
    const auto held = observations(h.dt);
    const std::vector<RobotObservation>& obs = *held;
    std::vector<std::array<double, 3>> v;  // world-frame vx, vy and the turn's speed
    for (size_t k = 0; k < obs.size(); ++k) {
      if (!onFootprint(obs[k], h.pose, p_.inlier_residual)) continue;
      const Pose2& w = obs[k].velocity;  // in the robot's frame: turned into the map's
      const double c = std::cos(obs[k].robot.yaw), sn = std::sin(obs[k].robot.yaw);
      v.push_back({c * w.x - sn * w.y, sn * w.x + c * w.y, w.yaw * p_.footprint.radius()});
    }
    velocity = {0.0, 0.0};
    if (v.empty()) return true;
    std::array<double, 3> m{0, 0, 0};
    for (const auto& x : v)
      for (int q = 0; q < 3; ++q) m[q] += x[q] / static_cast<double>(v.size());
    velocity = {m[0], m[1]};
    double ss = 0.0;
    for (const auto& x : v)
      for (int q = 0; q < 3; ++q) ss += (x[q] - m[q]) * (x[q] - m[q]);
    return std::sqrt(ss / static_cast<double>(v.size())) >= p_.clock_speed_spread;
  }

  /** Footprint residuals of the candidates near the hypothesis, a few rounds with shrinking
   * gates (the clock offset held at h.dt when \a fix_clock). */
  void solve(Hypothesis& h, RobotTargetFit& fit, bool fix_clock, bool widest_only = false) const {
    for (double gate : {kWidestGate, 0.15, 0.08, p_.inlier_residual}) {
      if (widest_only && gate < kWidestGate) break;
      const auto held = observations(h.dt);
      const std::vector<RobotObservation>& obs = *held;
      std::vector<size_t> near;
      for (size_t k = 0; k < obs.size(); ++k)
        if (onFootprint(obs[k], h.pose, gate)) near.push_back(k);
      if (near.size() < 3) break;
      // One cost per detection, the Cauchy loss (scale 2) on each return's residual.
      FitProblem problem;
      for (size_t k : evenly(near.size(), p_.max_detections)) {
        const RobotObservation& o = obs[near[k]];
        const auto& pts = o.candidate->points;
        std::vector<Point2> used;
        for (size_t q : evenly(pts.size(), p_.max_points_per_detection)) used.push_back(pts[q]);
        problem.costs.push_back(std::make_unique<FootprintBatchCost>(
            std::move(used), o.robot, o.velocity, &p_.footprint, 1.0 / p_.point_sigma, 2.0));
      }
      // Weak: only where the detections cannot tell an offset from a shift along the path.
      problem.clock_base = h.dt;
      problem.clock_w = 1.0 / std::max(1e-3, p_.max_clock_offset);
      problem.lo = -p_.max_clock_offset - h.dt;
      problem.hi = p_.max_clock_offset - h.dt;
      problem.fix_clock = fix_clock;
      Eigen::Vector4d x(h.pose.x, h.pose.y, h.pose.yaw, 0.0);
      problem.minimise(x, 30);
      h.pose = {x(0), x(1), wrapAngle(x(2))};
      h.dt += x(3);
      if (!fix_clock) fit.clock_offset_std = problem.clockStd(x);
    }
  }

  /** The fit's figures for the hypothesis as it is: detections, RMS, spread, coverage. */
  void evaluate(const Hypothesis& h, RobotTargetFit& fit) const {
    fit.pose = h.pose;
    fit.clock_offset = -h.dt;  // the robot was at stamp + dt: the sensor's clock is -dt ahead
    const auto held = observations(h.dt);
    const std::vector<RobotObservation>& obs = *held;
    fit.candidates = 0;
    fit.inliers.clear();
    double ss = 0.0;
    size_t n = 0;
    Point2 lo{1e300, 1e300}, hi{-1e300, -1e300};
    for (size_t k = 0; k < obs.size(); ++k) {
      if (!obs[k].candidate) continue;
      ++fit.candidates;
      if (!onFootprint(obs[k], h.pose, p_.inlier_residual)) continue;
      fit.inliers.push_back(k);
      const FootprintFrame frame(obs[k].robot, obs[k].velocity, h.pose, 0.0, p_.footprint);
      for (const Point2& q : obs[k].candidate->points) {
        const double v = frame.distance(q);
        if (std::abs(v) > 2.0 * p_.inlier_residual) continue;  // not the body (a leg, a wall)
        ss += v * v;
        ++n;
      }
      lo = {std::min(lo.x, obs[k].robot.x), std::min(lo.y, obs[k].robot.y)};
      hi = {std::max(hi.x, obs[k].robot.x), std::max(hi.y, obs[k].robot.y)};
    }
    fit.detections = fit.inliers.size();
    fit.rms = n ? std::sqrt(ss / static_cast<double>(n)) : 0.0;
    fit.spread = fit.detections ? std::hypot(hi.x - lo.x, hi.y - lo.y) : 0.0;
    fit.coverage = coverage(h.pose, h.dt, fit.inliers, fit.in_view_scans);
  }

  /** Of the scans in which the trajectory puts the robot inside the area the candidates cover
   * and in the sensor's line of sight, the fraction in which it was detected. A trajectory that
   * is not the robot's (a clock seconds off, another robot) agrees on a stretch at most; a pose
   * that is not the sensor's sees the robot drive through its view unseen. The candidates are
   * the robot's near faces: its centre is at least the footprint's inscribed radius farther (a
   * sensor that sees the robot at one distance only, through a door, had no scan in view; the
   * circumscribed radius counted robots beyond the sensor's range as missed). */
  double coverage(const Pose2& pose, double dt, const std::vector<size_t>& inliers,
                  size_t& in_view) const {
    double reach = 0.0, bearing = 0.0;
    for (const RobotCandidate& c : cands_) {
      reach = std::max(reach, std::hypot(c.centroid.x, c.centroid.y));
      bearing = std::max(bearing, std::abs(std::atan2(c.centroid.y, c.centroid.x)));
    }
    std::vector<double> detected;
    for (size_t k : inliers) detected.push_back(cands_[k].stamp);
    std::sort(detected.begin(), detected.end());
    std::vector<double> stamps = scan_stamps_;
    if (stamps.empty()) {
      for (const RobotCandidate& c : cands_) stamps.push_back(c.stamp);
      stamps.erase(std::unique(stamps.begin(), stamps.end()), stamps.end());
    }
    const Pose2 inv = pose.inverse();
    // The robot's near face is at least its inscribed radius short of its centre.
    const double inscribed = std::abs(p_.footprint.edgeDistance(0.0, 0.0));
    size_t seen = 0;
    in_view = 0;
    for (double t : stamps) {
      Pose2 robot;
      if (!motion_(t + dt, robot, nullptr)) continue;
      const Point2 q = inv.transform({robot.x, robot.y});
      if (std::hypot(q.x, q.y) > reach + inscribed ||
          std::abs(std::atan2(q.y, q.x)) > bearing)
        continue;
      if (visible_ && !visible_(q)) continue;
      ++in_view;
      seen += std::binary_search(detected.begin(), detected.end(), t);
    }
    return in_view ? static_cast<double>(seen) / static_cast<double>(in_view) : 0.0;
  }

  /** Each candidate with the robot's motion at its stamp + dt (candidate null: off the path).
   * The last few offsets' are kept: the fits ask for the same offset (mostly 0) again and again,
   * and each asks the trajectory once per candidate. */
  std::shared_ptr<const std::vector<RobotObservation>> observations(double dt) const {
    for (const auto& [t, o] : observed_)
      if (t == dt) return o;
    auto out = std::make_shared<std::vector<RobotObservation>>(cands_.size());
    for (size_t k = 0; k < cands_.size(); ++k)
      if (motion_(cands_[k].stamp + dt, (*out)[k].robot, &(*out)[k].velocity))
        (*out)[k].candidate = &cands_[k];
    constexpr size_t kKept = 4;
    if (observed_.size() >= kKept) observed_.erase(observed_.begin());
    observed_.emplace_back(dt, out);
    return out;
  }

 private:
  const std::vector<RobotCandidate>& cands_;
  const RobotMotionAt& motion_;
  const RobotDetectionParams& p_;
  const RobotVisible& visible_;
  const std::vector<double>& scan_stamps_;
  std::vector<double> dts_;
  mutable std::vector<Positions> positions_;  ///< positions(dt)'s, per offset of dts_
  mutable Positions off_grid_;                 ///< ... of an offset off the grid (not kept)
  std::vector<Point2> centres_;
  std::vector<double> reach_;  ///< per candidate, its returns' farthest from its centroid (m)
  mutable std::vector<std::pair<double, std::shared_ptr<const std::vector<RobotObservation>>>>
      observed_;  ///< observations(dt)'s, by dt
};

}  // namespace

RobotTargetFit fitSensorToRobot(const std::vector<RobotCandidate>& candidates,
                                const RobotMotionAt& motion, const RobotDetectionParams& p,
                                const Pose2* guess, const RobotVisible& visible,
                                const std::vector<double>& scan_stamps, bool search) {
  RobotTargetFit fit;
  fit.candidates = candidates.size();
  if (candidates.size() < static_cast<size_t>(std::max(2, p.min_detections))) {
    fit.message = "too few robot candidates (" + std::to_string(candidates.size()) + ")";
    return fit;
  }
  const Fitter f(candidates, motion, p, visible, scan_stamps);
  Hypothesis h;
  if (guess) h = f.searchClock(*guess);
  if (guess && !search) {  // a check of the guess as it is: its detections and coverage
    h.pose = *guess;
    f.evaluate(h, fit);
    fit.ok = fit.detections >= static_cast<size_t>(p.min_detections) && fit.coverage >= p.min_coverage;
    if (!fit.ok) fit.message = "the guess explains " + std::to_string(fit.detections) + " detections";
    return fit;
  }
  // A usable guess is refined first. Without one, or when it gives no fit (a filter that slid
  // along a corridor still puts 15 of many people's candidates on the trajectory by chance:
  // measured on plain corridors, 10-62 % coverage), the search's best hypotheses are each
  // refined: the best by the centres may refine into a wrong basin among many people (measured
  // on a sparse view: 0.3 m / 7 deg off with 43 % coverage, where the third refined to 1 cm).
  // An ok fit wins over any other, then the one with the most detections. The search runs even
  // when the guess gives an ok fit: a guess that a person walking the robot's path late agrees
  // with passes the checks too (measured: a live fit from 44 detections put a sensor 11.8 m off,
  // where the search's fit has 240); the search's fit replaces the guess's when it has at least
  // 1.5 times its detections.
  constexpr size_t kStarts = 4;
  constexpr double kSameFitXy = 0.1, kSameFitYaw = 2.0 * kPi / 180.0, kSameFitDt = 0.05;
  constexpr double kReplaceRatio = 1.5;
  constexpr double kNearGuessXy = 1.0, kNearGuessYaw = 10.0 * kPi / 180.0;
  constexpr double kProbedTolerance = 2.0;  // a probed start is on its way into the fit
  const size_t min_detections = static_cast<size_t>(p.min_detections);
  RobotTargetFit best;
  bool have = false;
  const auto refineFrom = [&](Hypothesis start, bool from_search) {
    RobotTargetFit t;
    t.candidates = fit.candidates;
    t.from_search = from_search;
    f.refine(start, t);
    if (t.detections < min_detections) {
      t.message = "only " + std::to_string(t.detections) + " candidates fit the footprint";
    } else if (t.spread < p.min_spread) {
      t.message = "the robot was detected over " + std::to_string(t.spread) + " m only";
    } else if (t.coverage < p.min_coverage) {
      t.message = "the robot was detected in " + std::to_string(static_cast<int>(100 * t.coverage)) +
                  " % of the scans it should be in (a trajectory or clock that is not the robot's)";
    } else {
      t.ok = true;
    }
    if (!have || (t.ok != best.ok ? t.ok : t.detections > best.detections)) {
      best = std::move(t);
      have = true;
    }
  };
  if (h.inliers >= min_detections) refineFrom(h, false);
  const bool guess_ok = have && best.ok;
  const RobotTargetFit from_guess = guess_ok ? best : RobotTargetFit{};
  size_t most = h.inliers;
  // A start next to a fit already found refines into that fit again (the same detections): not
  // refined twice. The clock offset tells two fits apart only where the motion tells it (a fit
  // whose clock is held at 0 takes any start near its pose back to 0). A start is checked as it
  // comes from the search, then after the widest round of the solve (within twice the
  // distances: the widest round stops short of the finer rounds' optimum, measured 0.1 m and
  // 3 deg on a start the full refinement took into the fit): the search's poses are the
  // centres' (biased), its offsets a grid's, and most of its starts are a known fit's pose a few
  // centimetres and a clock step or two off (measured on the paper scenario, seed 42: of the
  // final fits' 14 refined starts 11 ended on a fit already found and 3 on no fit, two thirds of
  // the fits' time). Once an ok fit is found, a start whose probe puts no more candidates within
  // its wide gate than that fit's detections is not refined: the later rounds' gates are
  // tighter and their poses near the probe's, so it would end with fewer.
  std::vector<RobotTargetFit> found;
  if (guess_ok) found.push_back(from_guess);
  const auto known = [&found](const Hypothesis& s, double tolerance = 1.0) {
    return std::any_of(found.begin(), found.end(), [&](const RobotTargetFit& t) {
      const PoseError d = poseError(s.pose, t.pose);
      return t.ok && d.xy < tolerance * kSameFitXy && d.yaw < tolerance * kSameFitYaw &&
             (!t.clock_observable || std::abs(s.dt + t.clock_offset) < kSameFitDt);
    });
  };
  // With the guess's fit ok, the search is there for another pose that explains clearly more of
  // the robot (the sensor 11.8 m off above): a start near that fit is not probed. Measured on the
  // paper scenario (seeds 2, 5): the starts within 1 m / 10 deg of it (0.1-0.7 m, 0.2-8.8 deg,
  // other clock offsets) all probed into it again, half of the fits' probes.
  const auto nearGuess = [&](const Hypothesis& s) {
    const PoseError d = poseError(s.pose, from_guess.pose);
    return guess_ok && d.xy < kNearGuessXy && d.yaw < kNearGuessYaw;
  };
  for (const Hypothesis& s : f.search(kStarts)) {
    most = std::max(most, s.inliers);
    if (s.inliers < min_detections || known(s) || nearGuess(s)) continue;
    if (have && best.ok) {  // a start that cannot end as a better ok fit is not refined
      const Hypothesis q = f.probe(s);
      if (known(q, kProbedTolerance) || q.inliers <= best.detections) continue;
    }
    refineFrom(s, true);
    if (best.ok) found.push_back(best);
  }
  // The guess's fit gives way only to a clearly better one (another mode that explains much more
  // of the robot): near it, a shift along a corridor traded for a clock offset can explain a few
  // more detections (measured: 255 at 0.23 s and 0.09 m along, against the right fit's).
  if (guess_ok && best.from_search &&
      static_cast<double>(best.detections) < kReplaceRatio * static_cast<double>(from_guess.detections))
    return from_guess;
  if (!have) {
    fit.from_search = true;
    fit.message = "no pose puts " + std::to_string(p.min_detections) +
                  " robot candidates on the robot's trajectory (best " + std::to_string(most) + ")";
    return fit;
  }
  return best;
}

}  // namespace ispace_mapshare
