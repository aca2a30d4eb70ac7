#include "ispace_mapshare/core/sensor_pose_filter.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

void SightingParams::validate() const {
  const auto need = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("sighting: ") + what);
  };
  need(sigma > 0 && std::isfinite(sigma), "sigma must be > 0");
  need(gate > 0 && std::isfinite(gate), "gate must be > 0");
  need(weight >= 0 && std::isfinite(weight), "weight must be >= 0");
  need(min_sightings >= 1, "min_sightings must be >= 1");
  need(capture > 0 && std::isfinite(capture), "capture must be > 0");
  need(prior_xy > 0 && std::isfinite(prior_xy), "prior_xy must be > 0");
  need(prior_yaw > 0 && std::isfinite(prior_yaw), "prior_yaw must be > 0");
  need(iterations >= 0, "iterations must be >= 0");
}

SensorPoseFilter::SensorPoseFilter(const SensorPoseFilterParams& p) : p_(p), rng_(p.seed) {
  if (p_.num_particles < 1)
    throw std::invalid_argument("SensorPoseFilter: num_particles must be >= 1");
  if (p_.sighting.enabled) p_.sighting.validate();
  est_.slope_diff = std::numeric_limits<double>::quiet_NaN();
}

Pose2 SensorPoseFilter::drawPrior() {
  if (prior_global_) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double r = prior_radius_ * std::sqrt(u(rng_)), a = 2.0 * kPi * u(rng_);
    return {prior_mean_.x + r * std::cos(a), prior_mean_.y + r * std::sin(a),
            wrapAngle(2.0 * kPi * u(rng_))};
  }
  std::uniform_int_distribution<size_t> pick(0, prior_modes_.size() - 1);
  const Pose2& m = prior_modes_[prior_modes_.size() > 1 ? pick(rng_) : 0];
  std::normal_distribution<double> nxy(0.0, prior_sxy_), nyaw(0.0, prior_syaw_);
  return {m.x + nxy(rng_), m.y + nxy(rng_), wrapAngle(m.yaw + nyaw(rng_))};
}

void SensorPoseFilter::initAround(const Pose2& guess, double sigma_xy, double sigma_yaw) {
  if (!guess.isFinite() || !(sigma_xy >= 0.0) || !(sigma_yaw >= 0.0))
    throw std::invalid_argument(
        "SensorPoseFilter::initAround: guess and sigmas must be finite, sigmas >= 0");
  est_ = SensorPoseEstimate{};
  history_.clear();
  reseed({guess}, sigma_xy, sigma_yaw);
  est_.state = SensorState::kUnseen;
}

void SensorPoseFilter::reseed(const std::vector<Pose2>& modes, double sigma_xy, double sigma_yaw) {
  if (modes.empty() || !(sigma_xy >= 0.0) || !(sigma_yaw >= 0.0) ||
      !std::all_of(modes.begin(), modes.end(), [](const Pose2& m) { return m.isFinite(); }))
    throw std::invalid_argument(
        "SensorPoseFilter::reseed: at least one mode, all finite, and sigmas >= 0");
  prior_global_ = false;
  prior_modes_ = modes;
  prior_sxy_ = sigma_xy;
  prior_syaw_ = sigma_yaw;
  particles_.assign(p_.num_particles, Particle{});
  for (size_t i = 0; i < particles_.size(); ++i)  // every mode itself is a candidate
    particles_[i].pose = i < modes.size() ? modes[i] : drawPrior();
  est_.mean = est_.best = modes.front();
  est_.covariance =
      Eigen::Vector3d(sigma_xy * sigma_xy, sigma_xy * sigma_xy, sigma_yaw * sigma_yaw).asDiagonal();
  est_.slope_diff = std::numeric_limits<double>::quiet_NaN();
  est_.state = SensorState::kTracking;
  converged_streak_ = 0;
}

void SensorPoseFilter::initGlobal(const Point2& center, double radius, int n) {
  if (!(radius > 0.0) || n < 1)
    throw std::invalid_argument("SensorPoseFilter::initGlobal: radius > 0 and n >= 1");
  prior_global_ = true;
  prior_mean_ = {center.x, center.y, 0.0};
  prior_radius_ = radius;
  particles_.assign(n, Particle{});
  for (auto& pt : particles_) pt.pose = drawPrior();
  est_ = SensorPoseEstimate{};
  est_.mean = est_.best = prior_mean_;
  est_.covariance = Eigen::Vector3d(radius * radius, radius * radius, kPi * kPi).asDiagonal();
  est_.slope_diff = std::numeric_limits<double>::quiet_NaN();
  history_.clear();
  converged_streak_ = 0;
}

double SensorPoseFilter::priorLogDensity(const Pose2& x) const {
  if (prior_global_) {
    const double r = std::hypot(x.x - prior_mean_.x, x.y - prior_mean_.y);
    return r <= prior_radius_ ? 0.0
                              : -0.5 * std::pow((r - prior_radius_) / (0.1 * prior_radius_), 2);
  }
  // The mixture's log density up to a constant (log-sum-exp over the modes).
  std::vector<double> l;
  for (const Pose2& m : prior_modes_) {
    const double dx = (x.x - m.x) / prior_sxy_, dy = (x.y - m.y) / prior_sxy_;
    const double dyaw = wrapAngle(x.yaw - m.yaw) / prior_syaw_;
    l.push_back(-0.5 * (dx * dx + dy * dy + dyaw * dyaw));
  }
  const double mx = *std::max_element(l.begin(), l.end());
  double sum = 0.0;
  for (double v : l) sum += std::exp(v - mx);
  return mx + std::log(sum);
}

Pose2 SensorPoseFilter::refineOnSightings(const LocalMap& map,
                                         const std::vector<RobotSighting>& sightings,
                                         const Pose2& start) const {
  const SightingParams& sp = p_.sighting;
  const RobotFootprint& fp = sp.footprint;
  const Eigen::Vector3d prior(1.0 / (sp.prior_xy * sp.prior_xy), 1.0 / (sp.prior_xy * sp.prior_xy),
                              1.0 / (sp.prior_yaw * sp.prior_yaw));
  const double w0 = 1.0 / (sp.sigma * sp.sigma);
  Pose2 x = start;
  for (int it = 0; it < sp.iterations; ++it) {
    const Eigen::Vector3d off(x.x - start.x, x.y - start.y, wrapAngle(x.yaw - start.yaw));
    Eigen::Matrix3d H = prior.asDiagonal();
    Eigen::Vector3d g = prior.cwiseProduct(off);
    int used = 0;
    const Pose2 inv = x.inverse();
    for (const RobotSighting& s : sightings) {
      // Where the static map hides the robot from this pose, its candidates are people.
      if (!inLineOfSight(map, inv.transform({s.robot.x, s.robot.y}), fp.radius())) continue;
      // The candidate the robot's pose at the scan's stamp points to (a person elsewhere is not).
      const std::vector<Point2>* best = nullptr;
      double bd = sp.capture;
      for (const std::vector<Point2>& c : s.candidates) {
        const double d = footprintMedianDistance(c, s.robot, s.velocity, x, 0.0, fp);
        if (d < bd) bd = d, best = &c;
      }
      if (!best) continue;
      ++used;
      const FootprintFrame f(s.robot, s.velocity, x, 0.0, fp);
      for (const Point2& p : *best) {
        double grad[4];  // by the sensor's x, y, yaw (and dt, unused: the clock is not moved)
        const double r = f.distance(p, grad);
        const Eigen::Vector3d j(grad[0], grad[1], grad[2]);
        const double w = w0 * (std::abs(r) <= sp.sigma ? 1.0 : sp.sigma / std::abs(r));  // Huber
        H += w * j * j.transpose();
        g += w * r * j;
      }
    }
    if (used < sp.min_sightings) return it == 0 ? start : x;
    const Eigen::Vector3d dx = -H.ldlt().solve(g);
    if (!dx.allFinite()) return start;
    x = {x.x + dx(0), x.y + dx(1), wrapAngle(x.yaw + dx(2))};
    if (dx.head<2>().norm() < 1e-4 && std::abs(dx(2)) < 1e-5) break;
  }
  return x;
}

double SensorPoseFilter::evaluate(const LocalMap& map, const std::vector<Point2>& world,
                                  const std::vector<RobotSighting>& sightings, Particle& pt,
                                  std::vector<Point2>& local, int& matched, double& ratio,
                                  double& slope) {
  transformPoints(pt.pose.inverse(), world, local);
  double ll = 0.0;
  // The slope before any move: recorded, and the proposal's rotation.
  const SlopeResult s = compareSlope(map.representativePoints(), local, p_.comparison.slope);
  slope = s.ok() ? s.diff : std::numeric_limits<double>::quiet_NaN();
  const Pose2 before = pt.pose;
  if (s.ok() && p_.slope_proposal &&
      s.final_assoc_dist <= p_.comparison.slope_max_pairing_distance) {
    // Rotate the particle about itself by the measured slope difference (the scan then agrees).
    pt.pose.yaw = wrapAngle(pt.pose.yaw - s.diff);
  }
  if (p_.refine) {
    const AlignmentResult a = alignToLocalMap(map, world, pt.pose, p_.alignment);
    if (a.updated && a.pose.isFinite()) pt.pose = a.pose;
  }
  bool moved = false;
  if (!sightings.empty() && p_.sighting.refine) {
    const Pose2 s = refineOnSightings(map, sightings, pt.pose);
    if (s.isFinite() && !(s.x == pt.pose.x && s.y == pt.pose.y && s.yaw == pt.pose.yaw)) {
      pt.pose = s;
      moved = true;
    }
  }
  if (p_.slope_proposal || p_.refine || moved) {
    transformPoints(pt.pose.inverse(), world, local);
    if (p_.prior_correction) ll += priorLogDensity(pt.pose) - priorLogDensity(before);
  }
  const Comparison cmp = compareScan(map, local, p_.comparison);
  matched = cmp.cells.matched_points;
  ratio = cmp.cells.ratio;
  return ll + cmp.loglik;
}

double SensorPoseFilter::sightingLogLik(const std::vector<RobotSighting>& sightings,
                                        const Pose2& pose, int& explained) const {
  const SightingParams& sp = p_.sighting;
  explained = 0;
  if (sightings.empty()) return 0.0;
  double cost = 0.0;
  for (const RobotSighting& s : sightings) {
    double d = std::numeric_limits<double>::infinity();
    for (const std::vector<Point2>& c : s.candidates)
      d = std::min(d, footprintMedianDistance(c, s.robot, s.velocity, pose, 0.0, sp.footprint));
    explained += d <= 2.0 * sp.sigma;
    const double r = std::min(d / sp.sigma, sp.gate);
    cost += r * r / (sp.gate * sp.gate);
  }
  return -sp.weight * cost / static_cast<double>(sightings.size());
}

ComparisonRecord SensorPoseFilter::update(const LocalMap& map, const std::vector<Point2>& world,
                                          double stamp,
                                          const std::vector<RobotSighting>& sightings_in) {
  if (particles_.empty()) throw std::logic_error("SensorPoseFilter::update before init");
  ComparisonRecord rec;
  rec.stamp = stamp;
  static const std::vector<RobotSighting> kNone;
  const std::vector<RobotSighting>& sightings = p_.sighting.enabled ? sightings_in : kNone;
  rec.sightings = static_cast<int>(sightings.size());
  std::vector<int> matched(particles_.size()), explained(particles_.size());
  std::vector<double> ratio(particles_.size()), slope(particles_.size()),
      sighted(particles_.size());
  // Each particle on its own (the map and the scan are read only): spread over the threads,
  // none for a handful.
  const size_t n = particles_.size();
  const size_t threads = std::min<size_t>(std::max(1, p_.threads), n / 8 + 1);
  std::vector<std::vector<Point2>> scratch(threads);
  parallelFor(n, static_cast<int>(threads), [&](size_t i, int worker) {
    particles_[i].log_w +=
        evaluate(map, world, sightings, particles_[i], scratch[worker], matched[i], ratio[i],
                 slope[i]);
    // At the pose steps 2 and 4 left it.
    sighted[i] = sightingLogLik(sightings, particles_[i].pose, explained[i]);
    particles_[i].log_w += sighted[i];
  });
  const auto best_it =
      std::max_element(particles_.begin(), particles_.end(),
                       [](const Particle& a, const Particle& b) { return a.log_w < b.log_w; });
  size_t bi = static_cast<size_t>(best_it - particles_.begin());
  ++est_.comparisons;
  rec.matched_cells = matched[bi];
  rec.match_ratio = ratio[bi];
  rec.slope_diff = slope[bi];
  // Normalise (log-sum-exp) and the effective sample size.
  const double mx = best_it->log_w;
  double sum = 0.0, sum2 = 0.0;
  for (auto& pt : particles_) {
    pt.log_w -= mx;
    const double w = std::exp(pt.log_w);
    sum += w;
    sum2 += w * w;
  }
  const double lsum = std::log(sum);
  for (auto& pt : particles_) pt.log_w -= lsum;
  rec.ess = sum * sum / sum2;

  rec.sightings_explained = explained[bi];
  rec.accepted = ratio[bi] >= p_.min_match_ratio;
  if (!rec.accepted && !sightings.empty() && p_.sighting.accept_alone) {
    // The static match is too poor; the sightings alone may still say where the sensor is.
    const size_t si = static_cast<size_t>(
        std::max_element(sighted.begin(), sighted.end()) - sighted.begin());
    if (explained[si] >= p_.sighting.min_sightings) {
      rec.accepted = rec.by_sightings = true;
      bi = si;
      rec.matched_cells = matched[bi];
      rec.match_ratio = ratio[bi];
      rec.slope_diff = slope[bi];
      rec.sightings_explained = explained[bi];
      double sum = 0.0, sum2 = 0.0;
      for (size_t i = 0; i < n; ++i) {
        const double w = std::exp(sighted[i] - sighted[bi]);
        sum += w;
        sum2 += w * w;
      }
      for (size_t i = 0; i < n; ++i)
        particles_[i].log_w = sighted[i] - sighted[bi] - std::log(sum);
      rec.ess = sum * sum / sum2;
    }
  }
  if (!rec.accepted) {
    // Wrong pairing or robot not really in view: forget this comparison's weights.
    for (auto& pt : particles_) pt.log_w = 0.0;
    converged_streak_ = 0;
    if (est_.state == SensorState::kUnseen) est_.state = SensorState::kTracking;
    rec.mean = est_.mean;
    rec.best = est_.best;
    history_.push_back(rec);
    return rec;
  }
  ++est_.accepted;
  est_.matched_cells = matched[bi];
  est_.match_ratio = ratio[bi];
  est_.slope_diff = slope[bi];
  est_.best = particles_[bi].pose;
  computeEstimate();
  rec.mean = est_.mean;
  rec.best = est_.best;

  const double sxy = std::sqrt(est_.covariance(0, 0) + est_.covariance(1, 1));
  const double syaw = std::sqrt(est_.covariance(2, 2));
  const bool tight = sxy < p_.converged_sigma_xy && syaw < p_.converged_sigma_yaw;
  converged_streak_ = tight ? converged_streak_ + 1 : 0;
  if (converged_streak_ >= p_.converged_min_comparisons) {
    est_.state = SensorState::kConverged;
  } else if (est_.state != SensorState::kConverged || !tight) {
    est_.state = SensorState::kTracking;
  }
  resample();
  history_.push_back(rec);
  return rec;
}

void SensorPoseFilter::computeEstimate() {
  std::vector<Pose2> poses(particles_.size());
  std::vector<double> w(particles_.size());
  for (size_t i = 0; i < particles_.size(); ++i) {
    poses[i] = particles_[i].pose;
    w[i] = std::exp(particles_[i].log_w);
  }
  est_.mean = weightedPoseMean(poses, w, &est_.covariance);
}

void SensorPoseFilter::resample() {
  const size_t n = particles_.size();
  const auto best =
      std::max_element(particles_.begin(), particles_.end(),
                       [](const Particle& a, const Particle& b) { return a.log_w < b.log_w; });
  const Pose2 best_pose = best->pose;
  std::vector<Particle> out;
  out.reserve(n);
  std::uniform_real_distribution<double> u(0.0, 1.0 / n);
  const double r = u(rng_);
  double c = std::exp(particles_[0].log_w);
  size_t i = 0;
  for (size_t m = 0; m < n; ++m) {
    const double target = r + static_cast<double>(m) / n;
    while (target > c && i + 1 < n) c += std::exp(particles_[++i].log_w);
    out.push_back({particles_[i].pose, 0.0});
  }
  std::normal_distribution<double> jxy(0.0, p_.jitter_xy), jyaw(0.0, p_.jitter_yaw);
  std::uniform_real_distribution<double> coin(0.0, 1.0);
  const bool inject = est_.state != SensorState::kConverged && p_.injection_ratio > 0.0;
  out[0].pose = best_pose;  // the current mode survives exactly, without jitter
  for (size_t m = 1; m < n; ++m) {
    if (inject && coin(rng_) < p_.injection_ratio) {
      out[m].pose = drawPrior();
      continue;
    }
    out[m].pose.x += jxy(rng_);
    out[m].pose.y += jxy(rng_);
    out[m].pose.yaw = wrapAngle(out[m].pose.yaw + jyaw(rng_));
  }
  particles_ = std::move(out);
}

}  // namespace ispace_mapshare
