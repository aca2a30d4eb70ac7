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
 * points, build() once (sorts them by cell and indexes the cells), then nearest(); a grid
 * queried unbuilt throws std::logic_error. Sorted, not a hash of vectors: the SLAM's slip check
 * builds one for every scan (no allocation per cell). Each entry holds its point's coordinates:
 * a query reads the entries of its cells in a row instead of the caller's array at their
 * indices (the scans' localisation spent most of its time in that loop). The cells are found in
 * an open-addressing table of the occupied ones (a multiply and a compare or two), not by
 * binary searches of the entries (a fifth of the localisation's time). A query searches the
 * cell it falls in first, then only the cells that could hold a point nearer than the nearest
 * so far: near a wall, that is most often the one cell (the 3 x 3 cells at the localisation's
 * first gate had been most of its time). */
class PointGrid {
 public:
  explicit PointGrid(double cell = 0.3) : cell_(cell) {}
  /** Point \a q, known to the caller as \a index (into its own array). */
  void add(const Point2& q, int index) {
    entries_.push_back({key(q), index, static_cast<uint32_t>(entries_.size()), q});
    built_ = false;
  }
  /** Sorts the points by cell, in the order they were added within one. */
  void build() {
    std::stable_sort(entries_.begin(), entries_.end(),
                     [](const Entry& a, const Entry& b) { return a.key < b.key; });
    size_t cells = 0;
    for (size_t k = 0; k < entries_.size(); ++k)
      cells += k == 0 || entries_[k].key != entries_[k - 1].key;
    bits_ = 3;  // at most half the slots used
    while ((size_t{1} << bits_) < 2 * cells) ++bits_;
    slots_.assign(size_t{1} << bits_, Slot{});
    for (size_t k = 0; k < entries_.size();) {
      size_t e = k + 1;
      while (e < entries_.size() && entries_[e].key == entries_[k].key) ++e;
      size_t h = slotOf(entries_[k].key);
      while (slots_[h].end != 0) h = (h + 1) & (slots_.size() - 1);
      slots_[h] = {entries_[k].key, static_cast<uint32_t>(k), static_cast<uint32_t>(e)};
      k = e;
    }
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
    uint32_t best_seq = 0;
    double bd = gate * gate;
    // Only the cells the gate's square overlaps, of the 3 x 3 around the query (at a gate of a
    // third of the cell, 1 to 4 cells instead of 9): a point nearer than the gate is in one of
    // them (1 nm of slack for the rounding of q -+ gate).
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
    // Of points equally near, the first added, whichever cell is searched first.
    const auto search = [&](int i, int j) {
      const Slot* c = find(key(i, j));
      if (!c) return;
      for (uint32_t k = c->begin; k < c->end; ++k) {
        const Entry& e = entries_[k];
        const double d = dist2(e.p, q);
        if (d < bd || (d == bd && best >= 0 && e.seq < best_seq))
          bd = d, best = e.index, best_seq = e.seq;
      }
    };
    search(ci, cj);
    // A neighbour's distance from q, along one axis (0 for q's own row or column; 1 nm less, for
    // the rounding of the cells' floors).
    const auto gap = [this](int c, int cq, double v) {
      const double d = c < cq ? v - (c + 1) * cell_ : c > cq ? c * cell_ - v : 0.0;
      return std::max(0.0, d - 1e-9);
    };
    for (int i = i0; i <= i1; ++i) {
      const double dx = gap(i, ci, q.x);
      for (int j = j0; j <= j1; ++j) {
        if (i == ci && j == cj) continue;
        const double dy = gap(j, cj, q.y);
        if (dx * dx + dy * dy <= bd) search(i, j);
      }
    }
    return best;
  }

 private:
  struct Entry {
    uint64_t key;
    int index;
    uint32_t seq;  ///< the order it was added in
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
  /** An occupied cell: its entries, [begin, end) (end = 0: a free slot). */
  struct Slot {
    uint64_t key = 0;
    uint32_t begin = 0, end = 0;
  };
  size_t slotOf(uint64_t k) const {
    return static_cast<size_t>((k * 0x9E3779B97F4A7C15ull) >> (64 - bits_));
  }
  /** Cell \a k's slot, or null when no point is in it. */
  const Slot* find(uint64_t k) const {
    if (slots_.empty()) return nullptr;
    for (size_t h = slotOf(k);; h = (h + 1) & (slots_.size() - 1)) {
      const Slot& s = slots_[h];
      if (s.end == 0) return nullptr;
      if (s.key == k) return &s;
    }
  }
  double cell_;
  std::vector<Entry> entries_;
  std::vector<Slot> slots_;
  int bits_ = 3;
  bool built_ = true;  ///< no point yet
};

}  // namespace ispace_mapshare
