#include "ispace_mapshare/core/grid_map.h"

#include <cmath>

namespace ispace_mapshare {

int trinary(float p, const MapServerThresholds& t) {
  if (p < 0.0f) return -1;
  if (p >= t.occupied) return 100;
  if (p <= t.free) return 0;
  return -1;
}

}  // namespace ispace_mapshare
