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
  /** An unmatched point on an observed, never hit cell below this occupancy is a conflict: the
   * sensor has seen through that spot, so the robot's return there contradicts the pose. */
  double free_probability = 0.1;
  /** Also return the distinct matched cells (for display); costs an allocation. */
  bool collect_cells = false;
};

struct CorrespondenceResult {
  int matched_points = 0;   ///< points on a static cell
  int points_in_map = 0;    ///< points inside the grid, on observed cells and within max_range
  int conflict_points = 0;  ///< unmatched points on cells the sensor saw as free
  double ratio = 0.0;       ///< matched_points / points_in_map (0 if none)
  std::vector<int> matched_cells;  ///< distinct matched cell indices (only if collect_cells)
};

/** \brief Score of a pose from a correspondence result: (matched - conflict_weight *
 * conflicts) / scan points. Normalised by the whole scan (not by the points inside the map,
 * which would reward pushing the scan out of the map), and penalising conflicts (without them,
 * sliding the local map over more of the robot's view would look better). */
double correspondenceScore(const CorrespondenceResult& r, size_t scan_points,
                           double conflict_weight = 1.0);

CorrespondenceResult countCorrespondences(const LocalMap& map,
                                          const std::vector<Point2>& scan_in_sensor,
                                          const CorrespondenceParams& p = {});

}  // namespace ispace_mapshare
