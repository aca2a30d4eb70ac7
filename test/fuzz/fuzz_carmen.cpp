// libFuzzer target: arbitrary text through the CARMEN log parser of mapshare_import; a bad line
// must be a ConfigError, never a crash, and every scan it returns must be well formed.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/carmen_log.h"

using namespace ispace_mapshare;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const CarmenLog log = parseCarmenLog(text, "fuzz");
    for (const CarmenScan& s : log.scans)
      if (!std::isfinite(s.angle_min) || !std::isfinite(s.angle_increment) ||
          !s.laser_pose.isFinite() || !s.robot_pose.isFinite())
        std::abort();
  } catch (const ConfigError&) {
  }
  return 0;
}
