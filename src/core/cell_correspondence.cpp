#include "ispace_mapshare/core/cell_correspondence.h"

#include <algorithm>

namespace ispace_mapshare {

double correspondenceScore(const CorrespondenceResult& r, size_t n, double w) {
  return n ? (r.matched_points - w * r.conflict_points) / static_cast<double>(n) : 0.0;
}

CorrespondenceResult countCorrespondences(const LocalMap& map, const std::vector<Point2>& scan,
                                          const CorrespondenceParams& p) {
  CorrespondenceResult r;
  const int w = map.width(), h = map.height();
  const int rad = std::max(0, p.match_radius_cells);
  const double max2 = p.max_range > 0.0 ? p.max_range * p.max_range : -1.0;
  for (const auto& q : scan) {
    if (max2 > 0.0 && q.x * q.x + q.y * q.y > max2) continue;
    const int idx = map.cellIndex(q);
    if (idx < 0 || !map.observed(idx)) continue;
    ++r.points_in_map;
    int hit = -1;
    if (map.isStatic(idx)) {
      hit = idx;
    } else if (rad > 0) {
      const int ci = idx % w, cj = idx / w;
      for (int j = std::max(0, cj - rad); j <= std::min(h - 1, cj + rad) && hit < 0; ++j)
        for (int i = std::max(0, ci - rad); i <= std::min(w - 1, ci + rad); ++i)
          if (map.isStatic(j * w + i)) {
            hit = j * w + i;
            break;
          }
    }
    if (hit < 0) {
      // Only cells the sensor saw through and never hit: walls seen at grazing angles are hit
      // in a few percent of the scans and must not count against a pose.
      const bool never_hit = map.hitsData().empty() ? true : map.hitsData()[idx] == 0;
      if (never_hit && map.probability(idx) < p.free_probability) ++r.conflict_points;
      continue;
    }
    ++r.matched_points;
    if (p.collect_cells) r.matched_cells.push_back(hit);
  }
  if (p.collect_cells) {
    std::sort(r.matched_cells.begin(), r.matched_cells.end());
    r.matched_cells.erase(std::unique(r.matched_cells.begin(), r.matched_cells.end()),
                          r.matched_cells.end());
  }
  r.ratio = r.points_in_map > 0 ? static_cast<double>(r.matched_points) / r.points_in_map : 0.0;
  return r;
}

}  // namespace ispace_mapshare
