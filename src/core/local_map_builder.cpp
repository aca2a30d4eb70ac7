#include "ispace_mapshare/core/local_map_builder.h"

#include <algorithm>
#include <cmath>
#include <cstring>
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

template <typename Visit>
void LocalMapBuilder::walkRay(double angle, double reach, Visit&& visit) const {
  const double inv = 1.0 / p_.resolution, step = 0.5 * p_.resolution;
  const int samples = static_cast<int>(std::ceil(reach / step));
  const double c = std::cos(angle), sn = std::sin(angle);
  int last = -1;
  for (int s = 0; s < samples; ++s) {
    const double d = (s + 0.5) * step;
    const int i = static_cast<int>(std::floor((d * c - geom_.origin_x) * inv));
    const int j = static_cast<int>(std::floor((d * sn - geom_.origin_y) * inv));
    const int idx = j * geom_.width + i;
    if (idx == last) continue;
    last = idx;
    if (!visit(idx, static_cast<float>(d))) return;
  }
}

ScanError LocalMapBuilder::insertScan(const LaserScan2D& scan) {
  const ScanError err = validateScan(scan);
  if (err != ScanError::kOk) return err;
  const double inv = 1.0 / p_.resolution;
  const double rmax = std::min(scan.range_max, p_.max_range);
  auto cellOf = [&](double x, double y) {
    const int i = static_cast<int>(std::floor((x - geom_.origin_x) * inv));
    const int j = static_cast<int>(std::floor((y - geom_.origin_y) * inv));
    return j * geom_.width + i;
  };
  // Each cell takes at most one update per scan: a hit if any beam of this scan ended in it,
  // otherwise a miss if a beam passed through it. Beams grazing a wall therefore never erase
  // the wall cells that their neighbours hit, and near cells are not cleared once per beam.
  ++scan_stamp_;
  if (scan_stamp_ == 0) {
    std::fill(mark_.begin(), mark_.end(), 0);
    scan_stamp_ = 1;
  }
  struct Beam {
    double ex, ey, len;
    bool hit;
    size_t index;
  };
  std::vector<Beam> beams;
  beams.reserve(scan.ranges.size());
  const Directions& dirs = directionsFor(scan);
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    const double r = scan.ranges[b];
    if (std::isnan(r) || r == -std::numeric_limits<float>::infinity() || r < scan.range_min)
      continue;
    const bool hit = std::isfinite(r) && r <= rmax;
    if (!hit && !p_.clear_on_no_return) continue;
    const double len = hit ? r : rmax;
    beams.push_back({len * dirs.c[b], len * dirs.s[b], len, hit, b});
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
  const Rays* rays = p_.clear_free_space && !beams.empty() ? raysFor(scan, rmax) : nullptr;
  // One cell of a ray up to the return: false once past it (or at a hit's end cell).
  const auto miss = [this](const Beam& bm, int end_idx, int idx, float enter) {
    if (enter >= bm.len || (bm.hit && idx == end_idx)) return false;
    if (mark_[idx] != scan_stamp_) {  // else already updated (hit or miss) in this scan
      mark_[idx] = scan_stamp_;
      observed_[idx] = 1;
      ++misses_[idx];
    }
    return true;
  };
  if (p_.clear_free_space)
    for (const Beam& bm : beams) {
      const int end_idx = cellOf(bm.ex, bm.ey);
      if (rays) {
        for (uint32_t k = rays->begin[bm.index], e = rays->begin[bm.index + 1]; k < e; ++k)
          if (!miss(bm, end_idx, rays->cell[k], rays->enter[k])) break;
      } else {
        walkRay(scan.angle_min + bm.index * scan.angle_increment, rmax, [&](int idx, float d) {
          return miss(bm, end_idx, idx, d);
        });
      }
    }
  ++scans_;
  return ScanError::kOk;
}

const LocalMapBuilder::Directions& LocalMapBuilder::directionsFor(const LaserScan2D& scan) {
  Directions& d = dirs_;
  if (d.c.size() == scan.ranges.size() && d.angle_min == scan.angle_min &&
      d.angle_increment == scan.angle_increment)
    return d;
  d.angle_min = scan.angle_min;
  d.angle_increment = scan.angle_increment;
  d.c.resize(scan.ranges.size());
  d.s.resize(scan.ranges.size());
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    const double a = scan.angle_min + b * scan.angle_increment;
    d.c[b] = std::cos(a);
    d.s[b] = std::sin(a);
  }
  return d;
}

const LocalMapBuilder::Rays* LocalMapBuilder::raysFor(const LaserScan2D& scan, double reach) {
  Rays& r = rays_;
  if (r.beams == scan.ranges.size() && r.angle_min == scan.angle_min &&
      r.angle_increment == scan.angle_increment && r.reach == reach)
    return &r;
  // At most a cell per half-cell sample: bound before walking.
  const double cells = std::ceil(reach / (0.5 * p_.resolution)) * scan.ranges.size();
  if (cells > static_cast<double>(p_.max_ray_cells)) return nullptr;
  r = Rays{scan.angle_min, scan.angle_increment, reach, scan.ranges.size(), {}, {}, {}};
  for (size_t b = 0; b < r.beams; ++b) {
    r.begin.push_back(static_cast<uint32_t>(r.cell.size()));
    walkRay(scan.angle_min + b * scan.angle_increment, reach, [&r](int idx, float d) {
      r.cell.push_back(idx);
      r.enter.push_back(d);
      return true;
    });
  }
  r.begin.push_back(static_cast<uint32_t>(r.cell.size()));
  return &r;
}

namespace {
constexpr char kMagic[8] = {'I', 'S', 'P', 'L', 'M', 'A', 'P', '1'};
template <typename T>
void put(std::string& b, const T& v) {
  b.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <typename T>
void putVec(std::string& b, const std::vector<T>& v) {
  b.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}
}  // namespace

std::string LocalMapBuilder::serialize() const {
  std::string b(kMagic, 8);
  put(b, geom_.resolution);
  put(b, p_.max_range);
  put(b, static_cast<int32_t>(geom_.width));
  put(b, static_cast<int32_t>(geom_.height));
  put(b, static_cast<uint64_t>(scans_));
  putVec(b, hits_);
  putVec(b, misses_);
  putVec(b, sum_x_);
  putVec(b, sum_y_);
  putVec(b, sum_n_);
  putVec(b, observed_);
  return b;
}

void LocalMapBuilder::deserialize(const std::string& b, const std::string& path) {
  size_t off = 0;
  auto take = [&](void* dst, size_t n) {
    if (off + n > b.size()) throw std::runtime_error("local map file '" + path + "' is truncated");
    std::memcpy(dst, b.data() + off, n);
    off += n;
  };
  char magic[8];
  take(magic, 8);
  if (std::memcmp(magic, kMagic, 8) != 0)
    throw std::runtime_error("'" + path + "' is not an ispace_mapshare local map");
  double res, range;
  int32_t w, h;
  uint64_t scans;
  take(&res, sizeof res);
  take(&range, sizeof range);
  take(&w, sizeof w);
  take(&h, sizeof h);
  take(&scans, sizeof scans);
  if (std::fabs(res - geom_.resolution) > 1e-9 || w != geom_.width || h != geom_.height)
    throw std::runtime_error("local map file '" + path + "' was built with resolution " +
                             std::to_string(res) + " and " + std::to_string(w) + "x" +
                             std::to_string(h) + " cells; this unit uses " +
                             std::to_string(geom_.resolution) + " and " +
                             std::to_string(geom_.width) + "x" + std::to_string(geom_.height));
  const size_t n = static_cast<size_t>(w) * h;
  std::vector<uint32_t> hits(n), misses(n), sn(n);
  std::vector<double> sx(n), sy(n);
  std::vector<uint8_t> obs(n);
  take(hits.data(), n * sizeof(uint32_t));
  take(misses.data(), n * sizeof(uint32_t));
  take(sx.data(), n * sizeof(double));
  take(sy.data(), n * sizeof(double));
  take(sn.data(), n * sizeof(uint32_t));
  take(obs.data(), n);
  if (off != b.size()) throw std::runtime_error("local map file '" + path + "' has trailing data");
  hits_ = std::move(hits);
  misses_ = std::move(misses);
  sum_x_ = std::move(sx);
  sum_y_ = std::move(sy);
  sum_n_ = std::move(sn);
  observed_ = std::move(obs);
  scans_ = scans;
}

LocalMap::ConstPtr LocalMapBuilder::build() const {
  const size_t n = hits_.size();
  std::vector<float> log_odds(n);
  std::vector<uint16_t> hits(n);
  for (size_t k = 0; k < n; ++k) {
    const double pr =
        (hits_[k] + p_.prior_hits) / (hits_[k] + misses_[k] + p_.prior_hits + p_.prior_misses);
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
  return LocalMap::build(geom_, std::move(log_odds), std::move(hits), std::move(centroids),
                         observed_, p_.features);
}

}  // namespace ispace_mapshare
