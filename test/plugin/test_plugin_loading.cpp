// This executable does NOT link the plugin: it proves the named error when the plugin is
// missing, and that mrpt::system::loadPluginModule() brings the map type in.
#include <gtest/gtest.h>

#include "ispace_mapshare/slam/mrpt_map_registry.h"

using namespace ispace_mapshare;

namespace {
const std::string kIni =
    std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/slam_pioneer_hokuyo.ini";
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
