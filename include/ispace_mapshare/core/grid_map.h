/** \file
 * \brief A global occupancy grid (map frame) and map_server's trinary interpretation of it.
 */
#pragma once

#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief Occupancy probabilities per cell (row-major, row 0 at origin_y), -1 = unknown. */
struct GridMap {
  double resolution = 0.1;
  double origin_x = 0.0, origin_y = 0.0;
  int width = 0, height = 0;
  std::vector<float> occupancy;
  bool empty() const { return width <= 0 || height <= 0; }
  float at(int i, int j) const { return occupancy[static_cast<size_t>(j) * width + i]; }
};

/** \brief map_server thresholds (its defaults). */
struct MapServerThresholds {
  double occupied = 0.65;
  double free = 0.196;
};

/** \brief Trinary value as map_server publishes it: 100 occupied, 0 free, -1 unknown. */
int trinary(float p, const MapServerThresholds& t = {});

}  // namespace ispace_mapshare
