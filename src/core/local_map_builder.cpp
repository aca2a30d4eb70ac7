#include "ispace_mapshare/core/local_map_builder.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ispace_mapshare {

LocalMapBuilder::LocalMapBuilder(const LocalMapBuilderParams& p) : p_(p) {
  if (!(p_.resolution > 0.0) || !(p_.max_range > 0.0))
    throw std::invalid_argument("LocalMapBuilder: resolution and max_range must be > 0");
  const int half = static_cast<int>(std::ceil(p_.max_range / p_.resolution)) + 2;
  geom_.resolution = p_.resolution;
  geom_.width = geom_.height = 2 * half;
  geom_.origin_x = geom_.origin_y = -half * p_.resolution;
  clear();
}

void LocalMapBuilder::clear() {
  const size_t n = static_cast<size_t>(geom_.width) * geom_.height;
  hits_.assign(n, 0);
  misses_.assign(n, 0);
  sum_x_.assign(n, 0.0);
  sum_y_.assign(n, 0.0);
  observed_.assign(n, 0);
  sum_n_.assign(n, 0);
  mark_.assign(n, 0);
  scan_stamp_ = 0;
  scans_ = 0;
}

ScanError LocalMapBuilder::insertScan(const LaserScan2D& scan) {
  const ScanError err = validateScan(scan);
  if (err != ScanError::kOk) return err;
  const double res = p_.resolution;
  const double rmax = std::min(scan.range_max, p_.max_range);
  auto cellOf = [&](double x, double y) {
    const int i = static_cast<int>(std::floor((x - geom_.origin_x) / res));
    const int j = static_cast<int>(std::floor((y - geom_.origin_y) / res));
    return j * geom_.width + i;
  };
  // Each cell takes at most one update per scan: a hit if any beam of this scan ended in it,
  // otherwise a miss if a beam passed through it. Beams grazing a wall therefore never erase
  // the wall cells that their neighbours hit, and near cells are not cleared once per beam.
  ++scan_stamp_;
  if (scan_stamp_ == 0) { std::fill(mark_.begin(), mark_.end(), 0); scan_stamp_ = 1; }
  struct Beam { double ex, ey, len; bool hit; };
  std::vector<Beam> beams;
  beams.reserve(scan.ranges.size());
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    const double r = scan.ranges[b];
    if (std::isnan(r) || r == -std::numeric_limits<float>::infinity() || r < scan.range_min) continue;
    const bool hit = std::isfinite(r) && r <= rmax;
    if (!hit && !p_.clear_on_no_return) continue;
    const double len = hit ? r : rmax;
    const double a = scan.angle_min + b * scan.angle_increment;
    beams.push_back({len * std::cos(a), len * std::sin(a), len, hit});
    if (hit) {
      const int idx = cellOf(beams.back().ex, beams.back().ey);
      if (mark_[idx] != scan_stamp_) {
        mark_[idx] = scan_stamp_;
        observed_[idx] = 1;
        ++hits_[idx];
      }
      sum_x_[idx] += beams.back().ex;
      sum_y_[idx] += beams.back().ey;
      ++sum_n_[idx];
    }
  }
  for (const Beam& bm : beams) {
    if (!p_.clear_free_space) break;
    // Walk the ray in half-cell steps; stop before the end cell of a hit.
    const int steps = static_cast<int>(std::ceil(bm.len / (0.5 * res)));
    const int end_idx = cellOf(bm.ex, bm.ey);
    for (int s = 0; s < steps; ++s) {
      const double t = (s + 0.5) / steps;
      const int idx = cellOf(t * bm.ex, t * bm.ey);
      if (bm.hit && idx == end_idx) break;
      if (mark_[idx] == scan_stamp_) continue;  // already updated (hit or miss) in this scan
      mark_[idx] = scan_stamp_;
      observed_[idx] = 1;
      ++misses_[idx];
    }
  }
  ++scans_;
  return ScanError::kOk;
}

LocalMap::ConstPtr LocalMapBuilder::build() const {
  const size_t n = hits_.size();
  std::vector<float> log_odds(n);
  std::vector<uint16_t> hits(n);
  for (size_t k = 0; k < n; ++k) {
    const double pr = (hits_[k] + p_.prior_hits) / (hits_[k] + misses_[k] + p_.prior_hits + p_.prior_misses);
    log_odds[k] = static_cast<float>(std::log(pr / (1.0 - pr)));
    hits[k] = static_cast<uint16_t>(std::min<uint32_t>(hits_[k], 65535));
  }
  std::vector<Point2> centroids(n);
  for (size_t k = 0; k < n; ++k) {
    if (sum_n_[k] > 0) {
      centroids[k] = {sum_x_[k] / sum_n_[k], sum_y_[k] / sum_n_[k]};
    } else {
      const int i = static_cast<int>(k) % geom_.width, j = static_cast<int>(k) / geom_.width;
      centroids[k] = {geom_.origin_x + (i + 0.5) * geom_.resolution,
                      geom_.origin_y + (j + 0.5) * geom_.resolution};
    }
  }
  return LocalMap::build(geom_, std::move(log_odds), std::move(hits), std::move(centroids), observed_, p_.features);
}

}  // namespace ispace_mapshare
