// libFuzzer target: arbitrary ini text through the map-type guards that SlamEngine runs first.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "ispace_mapshare/slam/mrpt_map_registry.h"

using namespace ispace_mapshare;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/ispace_mapshare_fuzz_" + std::to_string(getpid()) + ".ini";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    (void)requestedMapTypes(path);
    checkRequestedMapTypes(path);
  } catch (const std::exception&) {
  }
  return 0;
}
