#include "ispace_mapshare/core/local_map.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ispace_mapshare {

float LocalMap::probability(int idx) const {
  return static_cast<float>(1.0 / (1.0 + std::exp(-static_cast<double>(log_odds_[idx]))));
}

bool LocalMap::hitWithin(int idx, double radius) const {
  if (hits_.empty() || idx < 0) return true;
  const int r = static_cast<int>(std::ceil(std::max(0.0, radius) / geom_.resolution - 1e-9));
  const int ci = idx % geom_.width, cj = idx / geom_.width;
  for (int j = std::max(0, cj - r); j <= std::min(geom_.height - 1, cj + r); ++j)
    for (int i = std::max(0, ci - r); i <= std::min(geom_.width - 1, ci + r); ++i)
      if (hits_[static_cast<size_t>(j) * geom_.width + i] > 0) return true;
  return false;
}

LocalMap::ConstPtr LocalMap::build(const Geometry& g, std::vector<float> log_odds,
                                   std::vector<uint16_t> hits, std::vector<Point2> centroids,
                                   std::vector<uint8_t> observed, const LocalMapFeatureParams& p) {
  const size_t n = static_cast<size_t>(g.width) * static_cast<size_t>(g.height);
  if (g.width <= 0 || g.height <= 0 || !(g.resolution > 0.0))
    throw std::invalid_argument("LocalMap::build: grid must have positive size and resolution");
  if (log_odds.size() != n || (!hits.empty() && hits.size() != n) ||
      (!centroids.empty() && centroids.size() != n) || (!observed.empty() && observed.size() != n))
    throw std::invalid_argument("LocalMap::build: per-cell vectors must have width*height entries");
  std::shared_ptr<LocalMap> m(new LocalMap());
  m->geom_ = g;
  m->fparams_ = p;
  m->log_odds_ = std::move(log_odds);
  m->hits_ = std::move(hits);
  m->centroids_ = std::move(centroids);
  m->observed_ = std::move(observed);
  m->computeFeatures();
  return m;
}

void LocalMap::computeFeatures() {
  findStaticCells();
  computeNormals();
  computeNearest();
  findRepresentativePoints();
}

void LocalMap::findStaticCells() {
  const int n = geom_.width * geom_.height;
  const double lo_static =
      std::log(fparams_.static_probability / (1.0 - fparams_.static_probability));
  static_slot_.assign(n, -1);
  static_cells_.clear();
  for (int idx = 0; idx < n; ++idx) {
    if (log_odds_[idx] < lo_static) continue;
    if (!hits_.empty() && hits_[idx] < fparams_.min_hits) continue;
    StaticCell c;
    c.index = idx;
    c.centroid = centroids_.empty() ? cellCenter(idx) : centroids_[idx];
    c.probability = probability(idx);
    static_slot_[idx] = static_cast<int>(static_cells_.size());
    static_cells_.push_back(c);
  }
}

// Structure normals: principal axes of the neighbouring static centroids.
void LocalMap::computeNormals() {
  const int rn =
      std::max(1, static_cast<int>(std::ceil(fparams_.normal_radius / geom_.resolution)));
  const double r2 = fparams_.normal_radius * fparams_.normal_radius;
  for (auto& c : static_cells_) {
    const int ci = c.index % geom_.width, cj = c.index / geom_.width;
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    int cnt = 0;
    for (int j = std::max(0, cj - rn); j <= std::min(geom_.height - 1, cj + rn); ++j)
      for (int i = std::max(0, ci - rn); i <= std::min(geom_.width - 1, ci + rn); ++i) {
        const int k = static_slot_[j * geom_.width + i];
        if (k < 0) continue;
        const Point2& q = static_cells_[k].centroid;
        if (dist2(q, c.centroid) > r2) continue;
        sx += q.x;
        sy += q.y;
        sxx += q.x * q.x;
        syy += q.y * q.y;
        sxy += q.x * q.y;
        ++cnt;
      }
    if (cnt < 3) continue;
    const double mx = sx / cnt, my = sy / cnt;
    // Closed-form eigen-decomposition of the 2x2 scatter matrix.
    const double a = sxx / cnt - mx * mx, b = sxy / cnt - mx * my, d = syy / cnt - my * my;
    const double tr = 0.5 * (a + d), det = a * d - b * b;
    const double disc = std::sqrt(std::max(0.0, tr * tr - det));
    const double l1 = tr + disc, l0 = tr - disc;
    if (l1 <= 0.0 || l0 > 0.1 * l1) continue;  // a blob or a corner, not a line
    // Direction of the line = eigenvector of l1; the normal is perpendicular to it.
    double dx = std::fabs(b) > 1e-15 ? b : (a >= d ? 1.0 : 0.0);
    double dy = std::fabs(b) > 1e-15 ? l1 - a : (a >= d ? 0.0 : 1.0);
    const double nn = std::hypot(dx, dy);
    c.normal = {-dy / nn, dx / nn};
  }
}

// Nearest static cell for every cell within nearest_radius.
void LocalMap::computeNearest() {
  const int n = geom_.width * geom_.height;
  nearest_.assign(n, -1);
  std::vector<float> best(n, std::numeric_limits<float>::max());
  const int rr =
      std::max(1, static_cast<int>(std::ceil(fparams_.nearest_radius / geom_.resolution)));
  const double rr2 = fparams_.nearest_radius * fparams_.nearest_radius;
  for (size_t k = 0; k < static_cells_.size(); ++k) {
    const auto& c = static_cells_[k];
    const int ci = c.index % geom_.width, cj = c.index / geom_.width;
    for (int j = std::max(0, cj - rr); j <= std::min(geom_.height - 1, cj + rr); ++j)
      for (int i = std::max(0, ci - rr); i <= std::min(geom_.width - 1, ci + rr); ++i) {
        const int idx = j * geom_.width + i;
        const float d = static_cast<float>(dist2(cellCenter(idx), c.centroid));
        if (d > rr2 || d >= best[idx]) continue;
        best[idx] = d;
        nearest_[idx] = static_cast<int>(k);
      }
  }
}

// Representative points: highest occupancy; ties -> farthest and closest from the sensor.
void LocalMap::findRepresentativePoints() {
  rep_ = RepresentativePoints{};
  if (static_cells_.size() >= 2) {
    float top = -std::numeric_limits<float>::max();
    for (const auto& c : static_cells_) top = std::max(top, log_odds_[c.index]);
    int far = -1, near = -1;
    double dfar = -1.0, dnear = std::numeric_limits<double>::max();
    std::vector<int> tied;
    for (const auto& c : static_cells_) {
      if (log_odds_[c.index] < top - fparams_.tie_tolerance) continue;
      tied.push_back(c.index);
      const Point2 cc = cellCenter(c.index);
      const double d = cc.x * cc.x + cc.y * cc.y;
      if (d > dfar) {
        dfar = d;
        far = c.index;
      }
      if (d < dnear) {
        dnear = d;
        near = c.index;
      }
    }
    if (tied.size() < 2) {
      // A single top cell: the second representative is the best of the rest (farthest on ties).
      float second = -std::numeric_limits<float>::max();
      int sec = -1;
      double dsec = -1.0;
      for (const auto& c : static_cells_) {
        if (c.index == far) continue;
        const Point2 cc = cellCenter(c.index);
        const double d = cc.x * cc.x + cc.y * cc.y;
        const float lo = log_odds_[c.index];
        if (lo > second + fparams_.tie_tolerance ||
            (std::fabs(lo - second) <= fparams_.tie_tolerance && d > dsec)) {
          second = lo;
          sec = c.index;
          dsec = d;
        }
      }
      near = sec;
    }
    if (far >= 0 && near >= 0 && far != near) {
      rep_.valid = true;
      rep_.cell1 = far;
      rep_.cell2 = near;
      // Sub-cell centroids: a cell centre is up to half a cell off the structure, which alone
      // tilts the line by up to res / |p1 - p2| rad.
      rep_.p1 = static_cells_[static_slot_[far]].centroid;
      rep_.p2 = static_cells_[static_slot_[near]].centroid;
    }
  }
}

}  // namespace ispace_mapshare
