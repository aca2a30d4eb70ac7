#include <gtest/gtest.h>

#include <sstream>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/map_io.h"
#include "ispace_mapshare/io/trajectory_io.h"

using namespace ispace_mapshare;

TEST(MapServerIo, WritesTrinaryPgmAndYamlAsMapSaver) {
  GridMap g;
  g.resolution = 0.05;
  g.origin_x = -1.0;
  g.origin_y = 2.0;
  g.width = 3;
  g.height = 2;
  // row 0 (y = origin): occupied, free, unknown; row 1: in-between values.
  g.occupancy = {0.9f, 0.1f, -1.0f, 0.7f, 0.19f, 0.5f};
  EXPECT_EQ(trinary(0.9f), 100);
  EXPECT_EQ(trinary(0.1f), 0);
  EXPECT_EQ(trinary(-1.0f), -1);
  EXPECT_EQ(trinary(0.5f), -1);
  const std::string prefix = "/tmp/ispace_mapshare_test_map";
  saveMapServerMap(g, prefix);
  const std::string pgm = readFile(prefix + ".pgm");
  const std::string header = "P5\n";
  ASSERT_EQ(pgm.compare(0, header.size(), header), 0);
  const std::string data = pgm.substr(pgm.size() - 6);
  // PGM row 0 is the top of the map (row 1 of the grid): 0.7 -> 0, 0.19 -> 254, 0.5 -> 205.
  EXPECT_EQ(static_cast<unsigned char>(data[0]), 0);
  EXPECT_EQ(static_cast<unsigned char>(data[1]), 254);
  EXPECT_EQ(static_cast<unsigned char>(data[2]), 205);
  EXPECT_EQ(static_cast<unsigned char>(data[3]), 0);
  EXPECT_EQ(static_cast<unsigned char>(data[4]), 254);
  EXPECT_EQ(static_cast<unsigned char>(data[5]), 205);
  const std::string yaml = readFile(prefix + ".yaml");
  EXPECT_NE(yaml.find("image: ispace_mapshare_test_map.pgm"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("resolution: 0.05"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("origin: [-1, 2, 0.0]"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("occupied_thresh: 0.65"), std::string::npos) << yaml;
}

TEST(TrajectoryIo, TumRoundTripAndNamedErrors) {
  const std::vector<TimedPose> t{{1.5, {1.0, -2.0, 0.3}}, {2.0, {1.5, -2.5, -3.0}}};
  const std::string path = "/tmp/ispace_mapshare_test.tum";
  writeFileAtomic(path, "# comment\n" + toTum(t));
  const auto back = loadTum(path);
  ASSERT_EQ(back.size(), 2u);
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_NEAR(back[i].first, t[i].first, 1e-6);
    EXPECT_NEAR(poseError(back[i].second, t[i].second).xy, 0.0, 1e-6);
    EXPECT_NEAR(poseError(back[i].second, t[i].second).yaw, 0.0, 1e-6);
  }
  writeFileAtomic(path, "1 2 3\n");
  try {
    loadTum(path);
    FAIL() << "a short line must be an error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("line 1"), std::string::npos) << e.what();
  }
}
