#include "ispace_mapshare/core/sensor_pose_filter.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

SensorPoseFilter::SensorPoseFilter(const SensorPoseFilterParams& p) : p_(p), rng_(p.seed) {
  if (p_.num_particles < 1)
    throw std::invalid_argument("SensorPoseFilter: num_particles must be >= 1");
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

double SensorPoseFilter::evaluate(const LocalMap& map, const std::vector<Point2>& world,
                                  Particle& pt, std::vector<Point2>& local, int& matched,
                                  double& ratio, double& slope) {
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
  if (p_.slope_proposal || p_.refine) {
    transformPoints(pt.pose.inverse(), world, local);
    if (p_.prior_correction) ll += priorLogDensity(pt.pose) - priorLogDensity(before);
  }
  const Comparison cmp = compareScan(map, local, p_.comparison);
  matched = cmp.cells.matched_points;
  ratio = cmp.cells.ratio;
  return ll + cmp.loglik;
}

ComparisonRecord SensorPoseFilter::update(const LocalMap& map, const std::vector<Point2>& world,
                                          double stamp) {
  if (particles_.empty()) throw std::logic_error("SensorPoseFilter::update before init");
  ComparisonRecord rec;
  rec.stamp = stamp;
  std::vector<int> matched(particles_.size());
  std::vector<double> ratio(particles_.size()), slope(particles_.size());
  // Each particle on its own (the map and the scan are read only): spread over the threads,
  // none for a handful.
  const size_t n = particles_.size();
  const size_t threads = std::min<size_t>(std::max(1, p_.threads), n / 8 + 1);
  std::vector<std::vector<Point2>> scratch(threads);
  parallelFor(n, static_cast<int>(threads), [&](size_t i, int worker) {
    particles_[i].log_w +=
        evaluate(map, world, particles_[i], scratch[worker], matched[i], ratio[i], slope[i]);
  });
  const auto best_it =
      std::max_element(particles_.begin(), particles_.end(),
                       [](const Particle& a, const Particle& b) { return a.log_w < b.log_w; });
  const size_t bi = static_cast<size_t>(best_it - particles_.begin());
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

  rec.accepted = ratio[bi] >= p_.min_match_ratio;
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
