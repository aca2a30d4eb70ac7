// libFuzzer target: arbitrary text through the sensors, calibration and scenario YAML parsers.
// A bad file must be a ConfigError (or std::exception), never a crash. FUZZ_PARSER selects one.
#include <cstdint>
#include <stdexcept>
#include <string>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/sim/scenario.h"

using namespace ispace_mapshare;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
#if FUZZ_PARSER == 0
    (void)parseSensorsYaml(text, "fuzz");
#elif FUZZ_PARSER == 1
    (void)parseCalibrationYaml(text, "fuzz");
#else
    (void)parseScenarioYaml(text, "fuzz", "/nonexistent");
#endif
  } catch (const std::exception&) {
  }
  return 0;
}
