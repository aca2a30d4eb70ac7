#include "ispace_mapshare/eval/trajectory_metrics.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "ispace_mapshare/io/calibration.h"

namespace ispace_mapshare {

std::vector<Relation> loadRelations(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path, "file", "cannot open");
  std::vector<Relation> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream ss(line);
    std::string first;
    if (!(ss >> first)) continue;  // blank
    std::istringstream all(line);
    double v[8];
    int k = 0;
    while (k < 8 && all >> v[k]) ++k;
    std::string rest;
    if (k != 8 || (all >> rest) ||
        !std::all_of(v, v + 8, [](double x) { return std::isfinite(x); }))
      throw ConfigError(
          path, "line " + std::to_string(n),
          "expected 't1 t2 x y z roll pitch yaw' (8 finite numbers), got '" + line + "'");
    out.push_back({v[0], v[1], {v[2], v[3], wrapAngle(v[7])}});
  }
  return out;
}

const TimedPose* nearestPose(const std::vector<TimedPose>& truth, double t, double tol) {
  auto it = std::lower_bound(truth.begin(), truth.end(), t,
                             [](const TimedPose& a, double v) { return a.first < v; });
  const TimedPose* best = nullptr;
  if (it != truth.end() && std::fabs(it->first - t) <= tol) best = &*it;
  if (it != truth.begin() && std::fabs(std::prev(it)->first - t) <= tol &&
      (!best || std::fabs(std::prev(it)->first - t) < std::fabs(best->first - t)))
    best = &*std::prev(it);
  return best;
}

std::vector<TimedPose> sortedByStamp(std::vector<TimedPose> v) {
  std::sort(v.begin(), v.end(),
            [](const TimedPose& a, const TimedPose& b) { return a.first < b.first; });
  return v;
}

AteResult absoluteTrajectoryError(const std::vector<TimedPose>& est,
                                  const std::vector<TimedPose>& truth_in, double tol) {
  const std::vector<TimedPose> truth = sortedByStamp(truth_in);
  std::vector<Point2> from, to;  // the matched positions: estimate, truth
  AteResult r;
  double se = 0.0;
  for (const auto& [t, p] : est) {
    const TimedPose* g = nearestPose(truth, t, tol);
    if (!g) continue;
    from.push_back({p.x, p.y});
    to.push_back({g->second.x, g->second.y});
    const double d2 = dist2(from.back(), to.back());
    se += d2;
    r.max = std::max(r.max, std::sqrt(d2));
  }
  r.matched = from.size();
  if (from.empty()) return r;
  r.rmse = std::sqrt(se / from.size());
  r.aligned_rmse = alignedRmse(from, to);
  return r;
}

double alignedRmse(const std::vector<Point2>& est, const std::vector<Point2>& truth) {
  if (est.empty()) return 0.0;
  // Closed-form SE(2) alignment of the estimate onto the truth.
  const Pose2 align = rigidFit(est, truth);
  double sa = 0.0;
  for (size_t k = 0; k < est.size(); ++k) sa += dist2(align.transform(est[k]), truth[k]);
  return std::sqrt(sa / est.size());
}

RelationsResult relationsError(const std::vector<TimedPose>& est_in,
                               const std::vector<Relation>& rel, double tol) {
  const std::vector<TimedPose> est = sortedByStamp(est_in);
  RelationsResult r;
  r.total = rel.size();
  std::vector<double> te, re;
  for (const Relation& x : rel) {
    const TimedPose* a = nearestPose(est, x.t1, tol);
    const TimedPose* b = nearestPose(est, x.t2, tol);
    if (!a || !b) continue;
    const Pose2 d = a->second.inverse().compose(b->second);
    const Pose2 e = x.delta.inverse().compose(d);
    te.push_back(std::hypot(e.x, e.y));
    re.push_back(rad2deg(std::fabs(wrapAngle(e.yaw))));
  }
  r.used = te.size();
  if (te.empty()) return r;
  auto stats = [](const std::vector<double>& v, double& mean, double& sd, double& sq) {
    double s = 0, s2 = 0;
    for (double x : v) s += x, s2 += x * x;
    mean = s / v.size();
    sq = s2 / v.size();
    sd = std::sqrt(std::max(0.0, sq - mean * mean));
  };
  stats(te, r.trans_mean, r.trans_std, r.trans_sq_mean);
  stats(re, r.rot_mean, r.rot_std, r.rot_sq_mean);
  return r;
}

std::vector<Relation> relationsFromTrajectory(const std::vector<TimedPose>& truth_in, size_t step,
                                              size_t random_pairs, uint64_t seed) {
  const std::vector<TimedPose> truth = sortedByStamp(truth_in);
  std::vector<Relation> out;
  if (truth.size() < 2) return out;
  auto add = [&](size_t i, size_t j) {
    out.push_back(
        {truth[i].first, truth[j].first, truth[i].second.inverse().compose(truth[j].second)});
  };
  for (size_t i = 0; step > 0 && i + step < truth.size(); i += step) add(i, i + step);
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> u(0, truth.size() - 1);
  for (size_t k = 0; k < random_pairs; ++k) {
    size_t i = u(rng), j = u(rng);
    if (i == j) continue;
    if (i > j) std::swap(i, j);
    add(i, j);
  }
  return out;
}

std::vector<Relation> localRelationsFromTrajectory(const std::vector<TimedPose>& truth_in,
                                                   double max_dist, size_t max_pairs,
                                                   uint64_t seed) {
  const std::vector<TimedPose> truth = sortedByStamp(truth_in);
  // Poses sorted by x, so each one's neighbours within max_dist are a short run.
  std::vector<size_t> by_x(truth.size());
  for (size_t i = 0; i < by_x.size(); ++i) by_x[i] = i;
  std::sort(by_x.begin(), by_x.end(),
            [&](size_t a, size_t b) { return truth[a].second.x < truth[b].second.x; });
  std::vector<std::pair<size_t, size_t>> pairs;  // (earlier, later)
  for (size_t a = 0; a < by_x.size(); ++a) {
    const Pose2& p = truth[by_x[a]].second;
    for (size_t b = a + 1; b < by_x.size() && truth[by_x[b]].second.x - p.x <= max_dist; ++b) {
      const Pose2& q = truth[by_x[b]].second;
      if (std::hypot(q.x - p.x, q.y - p.y) > max_dist) continue;
      pairs.push_back(std::minmax(by_x[a], by_x[b]));
    }
  }
  std::sort(pairs.begin(), pairs.end());  // the same draw whatever the sort by x left
  if (pairs.size() > max_pairs) {
    std::mt19937_64 rng(seed);
    std::shuffle(pairs.begin(), pairs.end(), rng);
    pairs.resize(max_pairs);
    std::sort(pairs.begin(), pairs.end());
  }
  std::vector<Relation> out;
  out.reserve(pairs.size());
  for (const auto& [i, j] : pairs)
    out.push_back(
        {truth[i].first, truth[j].first, truth[i].second.inverse().compose(truth[j].second)});
  return out;
}

}  // namespace ispace_mapshare
