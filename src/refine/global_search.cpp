#include "ispace_mapshare/refine/global_search.h"

#include <algorithm>
#include <cmath>
#include <queue>

namespace ispace_mapshare {

/** The hit likelihood per cell and its max-pooled pyramid: level h holds, at cell (i, j), the
 * maximum over the block [i, i + 2^h) x [j, j + 2^h). Cells outside the map score 0. */
class GlobalSearchMap::Pyramid {
 public:
  Pyramid(const GridMap& m, const GlobalSearchParams& p) : w_(m.width), h_(m.height) {
    const int r = std::max(1, static_cast<int>(std::ceil(3.0 * p.hit_sigma / m.resolution)));
    std::vector<float> base(static_cast<size_t>(w_) * h_, 0.0f);
    for (int j = 0; j < h_; ++j)
      for (int i = 0; i < w_; ++i) {
        if (m.at(i, j) < p.occupied) continue;
        for (int dj = -r; dj <= r; ++dj)
          for (int di = -r; di <= r; ++di) {
            const int x = i + di, y = j + dj;
            if (x < 0 || y < 0 || x >= w_ || y >= h_) continue;
            const double d2 = (di * di + dj * dj) * m.resolution * m.resolution;
            float& c = base[static_cast<size_t>(y) * w_ + x];
            c = std::max(c, static_cast<float>(std::exp(-0.5 * d2 / (p.hit_sigma * p.hit_sigma))));
          }
      }
    levels_.push_back(std::move(base));
    for (int lv = 1; lv <= p.depth; ++lv) {
      const std::vector<float>& prev = levels_.back();
      const int half = 1 << (lv - 1);
      std::vector<float> next(prev.size(), 0.0f);
      for (int j = 0; j < h_; ++j)
        for (int i = 0; i < w_; ++i) {
          float v = prev[static_cast<size_t>(j) * w_ + i];
          if (i + half < w_) v = std::max(v, prev[static_cast<size_t>(j) * w_ + i + half]);
          if (j + half < h_) v = std::max(v, prev[static_cast<size_t>(j + half) * w_ + i]);
          if (i + half < w_ && j + half < h_)
            v = std::max(v, prev[static_cast<size_t>(j + half) * w_ + i + half]);
          next[static_cast<size_t>(j) * w_ + i] = v;
        }
      levels_.push_back(std::move(next));
    }
  }
  /** Level \a lv at cell (i, j); a block starting left of / below the map still sees the part
   * of it inside (the block's max is taken from its first in-map cell on). */
  float at(int lv, int i, int j) const {
    const int span = (1 << lv) - 1;
    if (i + span < 0 || j + span < 0 || i >= w_ || j >= h_) return 0.0f;
    return levels_[lv][static_cast<size_t>(std::max(j, 0)) * w_ + std::max(i, 0)];
  }
  const float* level(int lv) const { return levels_[lv].data(); }
  int width() const { return w_; }
  int height() const { return h_; }

 private:
  int w_, h_;
  std::vector<std::vector<float>> levels_;
};

namespace {
struct Node {
  double bound;
  int yaw, i, j, level;  ///< translation block of 2^level cells starting at cell offset (i, j)
  bool operator<(const Node& o) const { return bound < o.bound; }
};

}  // namespace

GlobalSearchMap::GlobalSearchMap(const GridMap& map, const GlobalSearchParams& p)
    : map_{map.origin_x, map.origin_y, map.resolution, map.width, map.height},
      p_(p),
      pyr_(map.empty() ? nullptr : std::make_unique<Pyramid>(map, p)) {}

GlobalSearchMap::~GlobalSearchMap() = default;

double GlobalSearchMap::score(const std::vector<Point2>& points, const Pose2& pose) const {
  if (!pyr_ || points.empty() || !pose.isFinite()) return 0.0;
  double s = 0.0;
  for (const Point2& q : points) {
    const Point2 w = pose.transform(q);
    const double u = std::floor((w.x - map_.origin_x) / map_.resolution);
    const double v = std::floor((w.y - map_.origin_y) / map_.resolution);
    if (u < 0 || v < 0 || u >= map_.width || v >= map_.height) continue;  // outside: 0
    s += pyr_->at(0, static_cast<int>(u), static_cast<int>(v));
  }
  return s / static_cast<double>(points.size());
}

GlobalSearchResult globalSearch(const GridMap& map, const std::vector<Point2>& points,
                                const GlobalSearchParams& p) {
  return GlobalSearchMap(map, p).search(points);
}

GlobalSearchResult GlobalSearchMap::search(const std::vector<Point2>& points) const {
  return search(points, nullptr);
}

GlobalSearchResult GlobalSearchMap::search(const std::vector<Point2>& points,
                                           const SearchWindow& window) const {
  return search(points, &window);
}

GlobalSearchResult GlobalSearchMap::search(const std::vector<Point2>& points,
                                           const SearchWindow* window) const {
  GlobalSearchResult res;
  if (!pyr_ || points.empty()) return res;
  if (window && !(window->center.isFinite() && window->radius_xy >= 0 &&
                  window->radius_yaw >= 0 && std::isfinite(window->radius_xy) &&
                  std::isfinite(window->radius_yaw) && std::isfinite(window->min_score) &&
                  std::isfinite(window->second_fraction)))
    return res;
  const Geometry& map = map_;
  const GlobalSearchParams& p = p_;
  const Pyramid& pyr = *pyr_;
  double rmax = 0.0;
  for (const auto& q : points) rmax = std::max(rmax, std::hypot(q.x, q.y));
  const double dyaw =
      p.yaw_step > 0 ? p.yaw_step : std::min(deg2rad(2.0), map.resolution / std::max(rmax, 1e-3));
  // The lattice searched: every yaw and every cell of the map, or the window's.
  int nyaw = static_cast<int>(std::ceil(2 * kPi / dyaw));
  double yaw0 = 0.0;
  int i_lo = 0, i_hi = map.width, j_lo = 0, j_hi = map.height;
  if (window && window->radius_yaw < kPi) {
    const int half = static_cast<int>(std::ceil(window->radius_yaw / dyaw));
    nyaw = 2 * half + 1;
    yaw0 = window->center.yaw - half * dyaw;
  }
  if (window) {
    const Pose2& c = window->center;
    const double r = window->radius_xy;
    auto cell = [&](double v, double origin) {
      return static_cast<int>(std::floor((v - origin) / map.resolution));
    };
    i_lo = cell(c.x - r, map.origin_x), i_hi = cell(c.x + r, map.origin_x) + 1;
    j_lo = cell(c.y - r, map.origin_y), j_hi = cell(c.y + r, map.origin_y) + 1;
  }
  // Per yaw, the points rotated and in cells relative to the translation offset; their cells'
  // bounding box, and each one's offset in the grid's row-major layout.
  struct Rotated {
    std::vector<std::pair<int, int>> cells;
    std::vector<long> offsets;
    int u_lo = 0, u_hi = 0, v_lo = 0, v_hi = 0;
  };
  std::vector<Rotated> rot(nyaw);
  const int gw = pyr.width(), gh = pyr.height();
  for (int k = 0; k < nyaw; ++k) {
    const double c = std::cos(yaw0 + k * dyaw), s = std::sin(yaw0 + k * dyaw);
    Rotated& r = rot[k];
    for (const auto& q : points) {
      const int u = static_cast<int>(std::floor((c * q.x - s * q.y) / map.resolution));
      const int v = static_cast<int>(std::floor((s * q.x + c * q.y) / map.resolution));
      r.cells.push_back({u, v});
      r.offsets.push_back(static_cast<long>(v) * gw + u);
      if (r.cells.size() == 1) r.u_lo = r.u_hi = u, r.v_lo = r.v_hi = v;
      r.u_lo = std::min(r.u_lo, u), r.u_hi = std::max(r.u_hi, u);
      r.v_lo = std::min(r.v_lo, v), r.v_hi = std::max(r.v_hi, v);
    }
  }
  auto score = [&](int lv, int k, int i, int j) {
    const Rotated& r = rot[k];
    double s = 0.0;
    if (i + r.u_lo >= 0 && j + r.v_lo >= 0 && i + r.u_hi < gw && j + r.v_hi < gh) {
      // Every point in the map: the level's cells read directly (what at() gives there).
      // Four sums, not one: the one sum's chain of additions was the search's time. The cells are
      // floats in [exp(-9), 1] or 0 at the defaults (hit_sigma a whole number of cells, its
      // 3-sigma disc), multiples of 2^-36, so a sum of fewer than 2^16 of them in double is exact
      // in any order; a finer hit_sigma than the map's cells can change the last bit.
      const float* base = pyr.level(lv) + static_cast<long>(j) * gw + i;
      const long* o = r.offsets.data();
      const size_t n = r.offsets.size(), n4 = n & ~size_t{3};
      double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
      for (size_t q = 0; q < n4; q += 4) {
        s0 += base[o[q]];
        s1 += base[o[q + 1]];
        s2 += base[o[q + 2]];
        s3 += base[o[q + 3]];
      }
      for (size_t q = n4; q < n; ++q) s0 += base[o[q]];
      s = (s0 + s1) + (s2 + s3);
    } else {
      for (const auto& [u, v] : r.cells) s += pyr.at(lv, i + u, j + v);
    }
    ++res.evaluated;
    return s / static_cast<double>(points.size());
  };
  // Translation offsets (i, j) = the sensor's cell.
  const int top = p.depth, block = 1 << top;
  // The sensor at the corner of cell (i, j): a point's cell is then (i, j) + its rotated offset.
  auto poseOf = [&](int k, int i, int j) {
    return Pose2{map.origin_x + i * map.resolution, map.origin_y + j * map.resolution,
                 wrapAngle(yaw0 + k * dyaw)};
  };
  const double min_score = window ? window->min_score : 0.0;
  // Whether every pose of a block lies within the separation of \a exclude: its yaw, and its
  // four corner cells (the disc is convex). Such a block is not searched for a second mode: each
  // of its poses would be expanded down to level 0 and skipped there.
  auto excluded = [&](const SearchCandidate* exclude, int k, int i, int j, int lv) {
    if (!exclude) return false;
    const Pose2 a = poseOf(k, i, j);
    if (!(std::fabs(wrapAngle(a.yaw - exclude->pose.yaw)) < p.separation_yaw)) return false;
    const double span = ((1 << lv) - 1) * map.resolution;
    for (const double dx : {0.0, span})
      for (const double dy : {0.0, span})
        if (!(std::hypot(a.x + dx - exclude->pose.x, a.y + dy - exclude->pose.y) < p.separation_xy))
          return false;
    return true;
  };
  auto search = [&](const SearchCandidate* exclude, double at_least) {
    SearchCandidate best;
    std::priority_queue<Node> open;
    for (int k = 0; k < nyaw; ++k)
      for (int j = j_lo; j < j_hi; j += block)
        for (int i = i_lo; i < i_hi; i += block) {
          if (excluded(exclude, k, i, j, top)) continue;
          const double b = score(top, k, i, j);
          if (b >= at_least) open.push({b, k, i, j, top});
        }
    while (!open.empty()) {
      const Node n = open.top();
      open.pop();
      if (best.found && n.bound <= best.score) break;  // best-first: nothing left can beat it
      if (n.level == 0) {
        const Pose2 pose = poseOf(n.yaw, n.i, n.j);
        if (exclude &&
            std::hypot(pose.x - exclude->pose.x, pose.y - exclude->pose.y) < p.separation_xy &&
            std::fabs(wrapAngle(pose.yaw - exclude->pose.yaw)) < p.separation_yaw)
          continue;
        best = {pose, n.bound, true};  // level 0: the bound is the score
        continue;
      }
      const int half = 1 << (n.level - 1);
      for (int dj = 0; dj < 2; ++dj)
        for (int di = 0; di < 2; ++di) {
          const int i = n.i + di * half, j = n.j + dj * half;
          if (i >= i_hi || j >= j_hi || excluded(exclude, n.yaw, i, j, n.level - 1)) continue;
          const double b = score(n.level - 1, n.yaw, i, j);
          if (b >= at_least && (!best.found || b > best.score))
            open.push({b, n.yaw, i, j, n.level - 1});
        }
    }
    return best;
  };
  res.best = search(nullptr, min_score);
  if (res.best.found)
    res.second = search(&res.best, window ? window->second_fraction * res.best.score : 0.0);
  return res;
}

}  // namespace ispace_mapshare
