/** \file
 * \brief The paper's "corresponding points" (Fig. 4, 5(3)): how many robot scan points, in the
 * sensor frame, land on occupied cells of the static local map.
 */
#pragma once

#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

struct CorrespondenceParams {
  /** A point also matches a static cell this many cells away (0 = the very cell). */
  int match_radius_cells = 0;
  /** Points farther than this from the sensor are not compared (m); <= 0 = no limit. */
  double max_range = 0.0;
  /** Also return the distinct matched cells (for display); costs an allocation. */
  bool collect_cells = false;
};

struct CorrespondenceResult {
  int matched_points = 0;   ///< points on a static cell
  int points_in_map = 0;    ///< points inside the grid, on observed cells and within max_range
  double ratio = 0.0;       ///< matched_points / points_in_map (0 if none)
  std::vector<int> matched_cells;  ///< distinct matched cell indices (only if collect_cells)
};

CorrespondenceResult countCorrespondences(const LocalMap& map, const std::vector<Point2>& scan_in_sensor,
                                          const CorrespondenceParams& p = {});

}  // namespace ispace_mapshare
