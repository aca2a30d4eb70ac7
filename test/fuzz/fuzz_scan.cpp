// libFuzzer target: arbitrary LaserScan headers and ranges through validation, the local map
// builder and the built map's features (what every fixed-sensor scan goes through).
#include <cstdint>
#include <cstring>
#include <vector>

#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/local_map_builder.h"

using namespace ispace_mapshare;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 5 * sizeof(double)) return 0;
  LaserScan2D s;
  double h[5];
  std::memcpy(h, data, sizeof h);
  s.angle_min = h[0];
  s.angle_max = h[1];
  s.angle_increment = h[2];
  s.range_min = h[3];
  s.range_max = h[4];
  const size_t n = (size - sizeof h) / sizeof(float);
  s.ranges.resize(n);
  if (n) std::memcpy(s.ranges.data(), data + sizeof h, n * sizeof(float));
  static LocalMapBuilder builder;  // accumulates over inputs, as a unit does over scans
  if (validateScan(s) == ScanError::kOk) {
    (void)scanToPoints(s, Pose2{0.1, -0.2, 0.3}, 5.0, 2);
    builder.insertScan(s);
    if (builder.scanCount() % 16 == 1) {
      const auto map = builder.build();
      (void)map->representativePoints();
    }
  } else {
    builder.insertScan(s);  // must refuse it, not crash
  }
  return 0;
}
