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

/** \brief Points in square cells: the nearest one to a query within a gate. add() the points,
 * build() once (sorts them by cell and indexes the cells), then nearest(); a grid queried
 * unbuilt throws std::logic_error. Sorted, not a hash of vectors: the SLAM's slip check builds
 * one for every scan (no allocation per cell). Each entry holds its point's coordinates: a query
 * reads the entries of its cells in a row instead of the caller's array at their indices (the
 * scans' localisation spent most of its time in that loop). The cells are found in an
 * open-addressing table of the occupied ones (a multiply and a compare or two), not by binary
 * searches of the entries (a fifth of the localisation's time). A query searches the cell it
 * falls in first, then ring by ring only the cells that could hold a point nearer than the
 * nearest so far: near a wall, most often that one cell (the 3 x 3 cells at the localisation's
 * first gate had been most of its time). */
class PointGrid {
 public:
  /** Cells of \a cell metres (finite, > 0, else std::invalid_argument). */
  explicit PointGrid(double cell = 0.3) : cell_(cell) {
    if (!(cell > 0.0) || !std::isfinite(cell))
      throw std::invalid_argument("PointGrid: the cell size must be finite and > 0");
  }
  /** Point \a q, known to the caller as \a index (into its own array); a point not finite, or
   * beyond a billion cells, is never found. */
  void add(const Point2& q, int index) {
    if (!(std::abs(q.x) < 1e9 * cell_) || !(std::abs(q.y) < 1e9 * cell_)) return;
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
   * near, the first added. Any gate: the cells around q's ring by ring, while a ring could hold
   * a point nearer than the nearest so far (a gate of more than 16 cells: every point). */
  int nearest(const Point2& q, double gate) const {
    if (!built_ && !entries_.empty())
      throw std::logic_error("PointGrid::nearest() before build()");
    // (Nothing is nearer than 0, nor than NaN; nothing is near a NaN or infinite query.)
    if (!(gate > 0.0) || !std::isfinite(q.x) || !std::isfinite(q.y)) return -1;
    int best = -1;
    uint32_t best_seq = 0;
    double bd = gate * gate;
    // Of points equally near, the first added, whichever cell is searched first.
    const auto consider = [&](const Entry& e) {
      const double d = dist2(e.p, q);
      if (d < bd || (d == bd && best >= 0 && e.seq < best_seq))
        bd = d, best = e.index, best_seq = e.seq;
    };
    const double g = gate + 1e-9;  // (1 nm of slack for the rounding of q -+ gate)
    if (!(g <= 16.0 * cell_) || !(std::abs(q.x) + g < 1e9 * cell_) ||
        !(std::abs(q.y) + g < 1e9 * cell_)) {
      for (const Entry& e : entries_) consider(e);
      return best;
    }
    const auto at = [this](double v) { return static_cast<int>(std::floor(v / cell_)); };
    const int ci = at(q.x), cj = at(q.y);
    const auto search = [&](int i, int j) {
      if (const Slot* c = find(key(i, j)))
        for (uint32_t k = c->begin; k < c->end; ++k) consider(entries_[k]);
    };
    search(ci, cj);
    // The cells the gate's square overlaps; a cell's distance from q along one axis (0 in q's
    // own row or column; 1 nm less, for the rounding of the cells' floors); q's distance from
    // its own cell's border, which a cell of ring r is at least (r - 1) cells farther than.
    const int i0 = at(q.x - g), i1 = at(q.x + g), j0 = at(q.y - g), j1 = at(q.y + g);
    const auto gap = [this](int c, int cq, double v) {
      const double d = c < cq ? v - (c + 1) * cell_ : c > cq ? c * cell_ - v : 0.0;
      return std::max(0.0, d - 1e-9);
    };
    const double border = std::max(
        0.0, std::min({q.x - ci * cell_, (ci + 1) * cell_ - q.x, q.y - cj * cell_,
                       (cj + 1) * cell_ - q.y}) - 1e-9);
    const auto visit = [&](int i, double dx, int j) {
      const double dy = gap(j, cj, q.y);
      if (dx * dx + dy * dy <= bd) search(i, j);
    };
    const int rings = std::max({ci - i0, i1 - ci, cj - j0, j1 - cj});
    for (int r = 1; r <= rings; ++r) {
      const double reach = (r - 1) * cell_ + border;
      if (reach * reach > bd) break;
      for (int i = std::max(ci - r, i0); i <= std::min(ci + r, i1); ++i) {
        const double dx = gap(i, ci, q.x);
        if (i == ci - r || i == ci + r) {  // a whole column of the ring
          for (int j = std::max(cj - r, j0); j <= std::min(cj + r, j1); ++j) visit(i, dx, j);
          continue;
        }
        if (cj - r >= j0) visit(i, dx, cj - r);  // its top and bottom cells
        if (cj + r <= j1) visit(i, dx, cj + r);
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
