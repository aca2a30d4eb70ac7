// This executable does NOT link the plugin: it proves the named error when the plugin is
// missing, and that mrpt::system::loadPluginModule() brings the map type in.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "ispace_mapshare/slam/mrpt_map_registry.h"

using namespace ispace_mapshare;

namespace {
const std::string kIni =
    std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/paper.ini";
}

TEST(PluginLoading, MissingPluginGivesTheNamedError) {
  ASSERT_FALSE(isMapTypeRegistered("distributedSensorsMap"));
  const auto req = requestedMapTypes(kIni);
  EXPECT_NE(std::find(req.begin(), req.end(), "distributedSensorsMap"), req.end());
  EXPECT_NE(std::find(req.begin(), req.end(), "occupancyGrid"), req.end());
  try {
    checkRequestedMapTypes(kIni);
    FAIL() << "an unregistered map type must not pass";
  } catch (const MapTypeError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("distributedSensorsMap"), std::string::npos) << what;
    EXPECT_NE(what.find("libispace_mapshare_mrpt_plugin.so"), std::string::npos) << what;
  }
}

TEST(PluginLoading, LoadPluginModuleRegistersTheMapType) {
  EXPECT_THROW(loadMrptPlugin("/nonexistent/libnothing.so"), MapTypeError);
  loadMrptPlugin(defaultPluginPath());
  EXPECT_TRUE(isMapTypeRegistered("distributedSensorsMap"));
  EXPECT_TRUE(isMapTypeRegistered("ispace_mapshare::mrpt_plugin::CDistributedSensorsMap"));
  const auto all = registeredMapTypes();
  EXPECT_NE(std::find(all.begin(), all.end(), "distributedSensorsMap"), all.end());
  EXPECT_NO_THROW(checkRequestedMapTypes(kIni));
}

TEST(PluginLoading, BadIniIsNamed) {
  EXPECT_THROW(requestedMapTypes("/nonexistent.ini"), MapTypeError);
}

/** The standard output of \a cmd (which must exit 0). */
std::string commandOutput(const std::string& cmd) {
  FILE* p = popen(cmd.c_str(), "r");
  EXPECT_NE(p, nullptr) << cmd;
  if (!p) return "";
  std::string out;
  char buf[512];
  while (fgets(buf, sizeof buf, p)) out += buf;
  EXPECT_EQ(pclose(p), 0) << cmd;
  return out;
}

// The plugin links the core and MRPT's OpenCV-free libraries only: MRPT's stock rbpf-slam,
// preloading it, loads no OpenCV, YAML parser or simulator with it; mrpt::maps and mrpt::obs
// come from the program that loads it.
TEST(PluginLoading, PluginNeedsOnlyTheCoreAndMrpt) {
  const std::string plugin = ISPACE_MAPSHARE_PLUGIN_PATH;
  const std::string out = commandOutput("readelf -d '" + plugin + "'");
  std::vector<std::string> needed;
  for (size_t k = out.find("Shared library: ["); k != std::string::npos;
       k = out.find("Shared library: [", k + 1))
    needed.push_back(out.substr(k + 17, out.find(']', k) - k - 17));
  ASSERT_FALSE(needed.empty()) << out;
  for (const std::string& lib : needed) {
    const bool ours = lib.find("ispace_mapshare") != std::string::npos;
    EXPECT_TRUE(!ours || lib == "libispace_mapshare_core.so") << lib;
    EXPECT_EQ(lib.find("opencv"), std::string::npos) << lib;
    EXPECT_EQ(lib.find("yaml"), std::string::npos) << lib;
    EXPECT_EQ(lib.find("mrpt-obs"), std::string::npos) << lib << " (it brings libmrpt-img and OpenCV)";
  }
  // Nor through any library it needs, at any depth.
  const std::string closure = commandOutput("ldd '" + plugin + "'");
  ASSERT_NE(closure.find("libmrpt-core"), std::string::npos) << closure;
  EXPECT_EQ(closure.find("opencv"), std::string::npos) << closure;
}
