/** \file
 * \brief Grids on disk: the global map in map_server's format, a local map builder's counts.
 */
#pragma once

#include <string>

#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/local_map_builder.h"

namespace ispace_mapshare {

/** \brief Writes \a prefix.pgm and \a prefix.yaml exactly as map_server's map_saver does
 * (trinary: 0 occupied, 254 free, 205 unknown; image path relative). Atomic. */
void saveMapServerMap(const GridMap& m, const std::string& prefix,
                      const MapServerThresholds& t = {});

/** \brief Saves a builder's accumulated counts (binary, atomic) so a restarted unit keeps its map. */
void saveLocalMapCounts(const LocalMapBuilder& b, const std::string& path);
/** \brief Loads counts saved by saveLocalMapCounts(); throws std::runtime_error naming the file
 * if it is unreadable, truncated or was built with another grid (resolution / size). */
void loadLocalMapCounts(LocalMapBuilder& b, const std::string& path);

}  // namespace ispace_mapshare
