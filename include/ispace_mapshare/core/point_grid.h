/** \file
 * \brief Points hashed into square cells, for the nearest point within a gate (the joint
 * refinement's correspondences, the loop search, the SLAM's slip check between two scans).
 */
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief Points in square cells: the nearest one to a query within a gate no larger than the
 * cell (of the 3 x 3 cells around the query, those the gate reaches are searched). add() the
 * points, build() once (sorts them by cell), then nearest(); a grid queried unbuilt throws
 * std::logic_error. Sorted, not hashed: the SLAM's slip check builds one for every scan (no
 * allocation per cell). Each entry holds its point's coordinates: a query reads the entries of
 * its cells in a row instead of the caller's array at their indices (the scans' localisation
 * spent most of its time in that loop). */
class PointGrid {
 public:
  explicit PointGrid(double cell = 0.3) : cell_(cell) {}
  /** Point \a q, known to the caller as \a index (into its own array). */
  void add(const Point2& q, int index) {
    entries_.push_back({key(q), index, q});
    built_ = false;
  }
  /** Sorts the points by cell, in the order they were added within one. */
  void build() {
    std::stable_sort(entries_.begin(), entries_.end(),
                     [](const Entry& a, const Entry& b) { return a.key < b.key; });
    built_ = true;
  }
  /** The index (add()'s) of the nearest point within \a gate of \a q, or -1; of points equally
   * near, the first added. */
  int nearest(const Point2& q, double gate) const {
    if (!built_ && !entries_.empty())
      throw std::logic_error("PointGrid::nearest() before build()");
    if (!(gate > 0.0)) return -1;  // (nothing is nearer than 0, nor than NaN)
    const int ci = static_cast<int>(std::floor(q.x / cell_)),
              cj = static_cast<int>(std::floor(q.y / cell_));
    int best = -1;
    double bd = gate * gate;
    // Only the cells the gate's square overlaps, of the 3 x 3 around the query (at a gate of a
    // third of the cell, 1 to 4 cells instead of 9): a point nearer than the gate is in one of
    // them, and they are visited in the same order, so the answer is the same (1 nm of slack for
    // the rounding of q -+ gate).
    const double g = gate + 1e-9;
    const auto lo = [this](double v, int c) {
      return std::max(c - 1, static_cast<int>(std::floor(v / cell_)));
    };
    const auto hi = [this](double v, int c) {
      return std::min(c + 1, static_cast<int>(std::floor(v / cell_)));
    };
    const bool all = g >= cell_;  // (the 3 x 3 cells, without the floors)
    const int i0 = all ? ci - 1 : lo(q.x - g, ci), i1 = all ? ci + 1 : hi(q.x + g, ci);
    const int j0 = all ? cj - 1 : lo(q.y - g, cj), j1 = all ? cj + 1 : hi(q.y + g, cj);
    // A row's cells are consecutive keys unless j crosses from -1 to 0 (the unsigned cast): one
    // binary search per row then, else one per cell; the same cells in the same order either
    // way (the binary searches were most of a query's time).
    const auto scan = [&](uint64_t lo_key, uint64_t hi_key) {
      auto it = std::lower_bound(entries_.begin(), entries_.end(), lo_key,
                                 [](const Entry& e, uint64_t v) { return e.key < v; });
      for (; it != entries_.end() && it->key <= hi_key; ++it) {
        const double d = dist2(it->p, q);
        if (d < bd) bd = d, best = it->index;
      }
    };
    const bool contiguous = j0 >= 0 || j1 < 0;
    for (int i = i0; i <= i1; ++i) {
      if (contiguous) {
        scan(key(i, j0), key(i, j1));
        continue;
      }
      for (int j = j0; j <= j1; ++j) scan(key(i, j), key(i, j));
    }
    return best;
  }

 private:
  struct Entry {
    uint64_t key;
    int index;
    Point2 p;
  };
  /** Cell (i, j) as one key; the unsigned casts keep negative cells well defined. */
  static uint64_t key(int i, int j) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(i)) << 32) | static_cast<uint32_t>(j);
  }
  uint64_t key(const Point2& q) const {
    return key(static_cast<int>(std::floor(q.x / cell_)),
               static_cast<int>(std::floor(q.y / cell_)));
  }
  double cell_;
  std::vector<Entry> entries_;
  bool built_ = true;  ///< no point yet
};

}  // namespace ispace_mapshare
