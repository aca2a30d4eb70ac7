#include "ispace_mapshare/refine/global_search.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace ispace_mapshare {

/** The hit likelihood per cell and its max-pooled pyramid: level h holds, at cell (i, j), the
 * maximum over the block [i, i + 2^h) x [j, j + 2^h). Cells outside the map score 0. Stored with
 * `pad` cells of zeros on every side (cell (i, j) of the map is (i + pad, j + pad) here). */
class GlobalSearchMap::Pyramid {
 public:
  /** For \a m, in the memory of the levels built before (none left over from them). */
  void build(const GridMap& m, const GlobalSearchParams& p, int pad) {
    pad_ = pad, w_ = m.width + 2 * pad, h_ = m.height + 2 * pad;
    const size_t cells = static_cast<size_t>(w_) * h_;
    levels_.resize(static_cast<size_t>(p.depth) + 1);
    const int r = std::max(1, static_cast<int>(std::ceil(3.0 * p.hit_sigma / m.resolution)));
    // The hit likelihood of a cell di, dj from an occupied one, once (not per occupied cell).
    const int side = 2 * r + 1;
    std::vector<float> disc(static_cast<size_t>(side) * side);
    for (int dj = -r; dj <= r; ++dj)
      for (int di = -r; di <= r; ++di) {
        const double d2 = (di * di + dj * dj) * m.resolution * m.resolution;
        disc[static_cast<size_t>(dj + r) * side + di + r] =
            static_cast<float>(std::exp(-0.5 * d2 / (p.hit_sigma * p.hit_sigma)));
      }
    std::vector<float>& base = levels_[0];
    base.assign(cells, 0.0f);
    for (int j = 0; j < m.height; ++j)
      for (int i = 0; i < m.width; ++i) {
        if (m.at(i, j) < p.occupied) continue;
        for (int dj = -r; dj <= r; ++dj)
          for (int di = -r; di <= r; ++di) {
            const int x = i + di, y = j + dj;
            if (x < 0 || y < 0 || x >= m.width || y >= m.height) continue;
            float& c = base[static_cast<size_t>(y + pad) * w_ + x + pad];
            c = std::max(c, disc[static_cast<size_t>(dj + r) * side + di + r]);
          }
      }
    for (int lv = 1; lv <= p.depth; ++lv) {
      const std::vector<float>& prev = levels_[lv - 1];
      const int half = 1 << (lv - 1);
      std::vector<float>& next = levels_[lv];
      next.assign(cells, 0.0f);
      // Only blocks that reach the map's cells can be other than 0.
      const int lo = std::max(0, pad - ((1 << lv) - 1));
      for (int j = lo; j < pad + m.height; ++j)
        for (int i = lo; i < pad + m.width; ++i) {
          float v = prev[static_cast<size_t>(j) * w_ + i];
          if (i + half < w_) v = std::max(v, prev[static_cast<size_t>(j) * w_ + i + half]);
          if (j + half < h_) v = std::max(v, prev[static_cast<size_t>(j + half) * w_ + i]);
          if (i + half < w_ && j + half < h_)
            v = std::max(v, prev[static_cast<size_t>(j + half) * w_ + i + half]);
          next[static_cast<size_t>(j) * w_ + i] = v;
        }
    }
  }
  /** Level \a lv at the stored cell (i, j); a block starting left of / below the stored cells
   * still sees the part of it inside (the block's max is taken from its first stored cell on). */
  float at(int lv, int i, int j) const {
    const int span = (1 << lv) - 1;
    if (i + span < 0 || j + span < 0 || i >= w_ || j >= h_) return 0.0f;
    return levels_[lv][static_cast<size_t>(std::max(j, 0)) * w_ + std::max(i, 0)];
  }
  const float* level(int lv) const { return levels_[lv].data(); }
  int pad() const { return pad_; }
  int width() const { return w_; }
  int height() const { return h_; }

 private:
  int pad_ = 0, w_ = 0, h_ = 0;
  std::vector<std::vector<float>> levels_;
};

namespace {
/** A block of the lattice and its bound. Ordered by bound, then (at the same bound) the coarser
 * block first and then the lower yaw, row, column: among poses that score the same, the search
 * gives the first in that order, whatever it had explored before (tighter bounds, the second
 * mode's search from the first's nodes). Ties happen: the scores are sums of few distinct cell
 * values. */
struct Node {
  double bound;
  int yaw, i, j, level;  ///< translation block of 2^level cells starting at cell offset (i, j)
  bool operator<(const Node& o) const {  // o is searched first
    if (bound != o.bound) return bound < o.bound;
    if (level != o.level) return level < o.level;
    if (yaw != o.yaw) return yaw > o.yaw;
    if (j != o.j) return j > o.j;
    return i > o.i;
  }
};

}  // namespace

GlobalSearchMap::GlobalSearchMap(const GridMap& map, const GlobalSearchParams& p, int margin)
    : p_(p), pyr_(std::make_unique<Pyramid>()) {
  rebuild(map, margin);
}

void GlobalSearchMap::rebuild(const GridMap& map, int margin) {
  if (!map.empty() && !(map.resolution > 0.0 && std::isfinite(map.resolution)))
    throw std::invalid_argument("GlobalSearchMap: the map's resolution must be finite and > 0");
  if (!map.empty() && map.occupancy.size() != static_cast<size_t>(map.width) * map.height)
    throw std::invalid_argument("GlobalSearchMap: the map has " +
                                std::to_string(map.occupancy.size()) + " cells, not " +
                                std::to_string(map.width) + " x " + std::to_string(map.height));
  map_ = {map.origin_x, map.origin_y, map.resolution, map.width, map.height};
  empty_ = map.empty();
  if (!empty_) pyr_->build(map, p_, std::max(0, margin));
}

GlobalSearchMap::~GlobalSearchMap() = default;

double GlobalSearchMap::score(const std::vector<Point2>& points, const Pose2& pose) const {
  if (empty_ || points.empty() || !pose.isFinite()) return 0.0;
  double s = 0.0;
  for (const Point2& q : points) {
    const Point2 w = pose.transform(q);
    const double u = std::floor((w.x - map_.origin_x) / map_.resolution);
    const double v = std::floor((w.y - map_.origin_y) / map_.resolution);
    if (u < 0 || v < 0 || u >= map_.width || v >= map_.height) continue;  // outside: 0
    s += pyr_->at(0, static_cast<int>(u) + pyr_->pad(), static_cast<int>(v) + pyr_->pad());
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
  if (empty_ || points.empty()) return res;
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
  // bounding box, and each one's offset in the stored cells' row-major layout.
  struct Rotated {
    std::vector<std::pair<int, int>> cells;
    std::vector<long> offsets;
    int u_lo = 0, u_hi = 0, v_lo = 0, v_hi = 0;
  };
  std::vector<Rotated> rot(nyaw);
  const int gw = pyr.width(), gh = pyr.height(), pad = pyr.pad();  // (the stored cells')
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
  // Four sums, not one: the one sum's chain of additions was the search's time. The cells are
  // floats in [exp(-9), 1] or 0 at the defaults (hit_sigma a whole number of cells, its 3-sigma
  // disc), multiples of 2^-36, so a sum of fewer than 2^16 of them in double is exact in any
  // order; a finer hit_sigma than the map's cells can change the last bit.
  const auto sum4 = [](size_t n, const auto& cell) {
    const size_t n4 = n & ~size_t{3};
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    for (size_t q = 0; q < n4; q += 4) {
      s0 += cell(q);
      s1 += cell(q + 1);
      s2 += cell(q + 2);
      s3 += cell(q + 3);
    }
    for (size_t q = n4; q < n; ++q) s0 += cell(q);
    return (s0 + s1) + (s2 + s3);
  };
  auto score = [&](int lv, int k, int node_i, int node_j) {
    const Rotated& r = rot[k];
    const int i = node_i + pad, j = node_j + pad;  // the stored cell
    double s = 0.0;
    if (i + r.u_lo >= 0 && j + r.v_lo >= 0 && i + r.u_hi < gw && j + r.v_hi < gh) {
      // Every point on the stored cells: read directly (what at() gives there).
      const float* base = pyr.level(lv) + static_cast<long>(j) * gw + i;
      const long* o = r.offsets.data();
      s = sum4(r.offsets.size(), [&](size_t q) { return base[o[q]]; });
    } else {  // some off them (the map's margin too narrow for this search)
      const auto* c = r.cells.data();
      s = sum4(r.cells.size(),
               [&](size_t q) { return pyr.at(lv, i + c[q].first, j + c[q].second); });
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
  // Best-first branch and bound from the nodes in \a start (bounds already evaluated), every
  // pose of the searched lattice in exactly one of them: the best leaf at or above \a at_least,
  // outside \a exclude's neighbourhood. \a rest (when given) receives the nodes evaluated and
  // not expanded, a partition of the lattice again (a node the search dropped is in it with its
  // bound, whatever that is; the leaf found too): the second mode's search starts from them
  // instead of from the top (measured, the loop search of a real log: 41 % of its bound
  // evaluations were the second mode's, each re-evaluating the first's nodes).
  auto search = [&](const SearchCandidate* exclude, double at_least,
                    const std::vector<Node>& start, std::vector<Node>* rest) {
    SearchCandidate best;
    std::vector<Node> open;  // a max-heap (std::priority_queue's, whose container is kept)
    const auto push = [&open](const Node& n) {
      open.push_back(n);
      std::push_heap(open.begin(), open.end());
    };
    for (const Node& n : start) {
      if (excluded(exclude, n.yaw, n.i, n.j, n.level)) continue;
      if (n.bound >= at_least)
        push(n);
      else if (rest)
        rest->push_back(n);
    }
    while (!open.empty()) {
      const Node n = open.front();
      if (best.found && n.bound <= best.score) break;  // best-first: nothing left can beat it
      std::pop_heap(open.begin(), open.end());
      open.pop_back();
      if (n.level == 0) {
        if (rest) rest->push_back(n);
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
          const Node c{score(n.level - 1, n.yaw, i, j), n.yaw, i, j, n.level - 1};
          if (c.bound >= at_least && (!best.found || c.bound > best.score))
            push(c);
          else if (rest)
            rest->push_back(c);
        }
    }
    if (rest) rest->insert(rest->end(), open.begin(), open.end());
    return best;
  };
  std::vector<Node> top_nodes;
  for (int k = 0; k < nyaw; ++k)
    for (int j = j_lo; j < j_hi; j += block)
      for (int i = i_lo; i < i_hi; i += block)
        top_nodes.push_back({score(top, k, i, j), k, i, j, top});
  std::vector<Node> rest;
  res.best = search(nullptr, min_score, top_nodes, &rest);
  if (res.best.found)
    res.second =
        search(&res.best, window ? window->second_fraction * res.best.score : 0.0, rest, nullptr);
  return res;
}

}  // namespace ispace_mapshare
