#include <gtest/gtest.h>

#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "ispace_mapshare/io/calibration.h"

using namespace ispace_mapshare;

namespace {
const char* kGood = R"(
sensors:
  - id: 0
    frame: sensor_0
    scan_topic: /sensor_0/scan
    initial_pose: {x: 0.3, y: -0.8, yaw_deg: -90.0}
    initial_sigma: {xy: 0.5, yaw_deg: 10.0}
    monitoring_range: 5.0
  - id: 3
    initial_pose: {x: 0.3, y: -5.6, yaw_deg: 90}
)";

std::string errorKey(const std::string& yaml) {
  try {
    parseSensorsYaml(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.key();
  }
  return "(no error)";
}

std::string tmpDir() {
  char t[] = "/tmp/ispace_calib_XXXXXX";
  return ::mkdtemp(t);
}

int countEntries(const std::string& dir) {
  int n = 0;
  DIR* d = opendir(dir.c_str());
  while (dirent* e = readdir(d)) n += e->d_name[0] != '.';
  closedir(d);
  return n;
}
}  // namespace

TEST(SensorsYaml, ParsesSchemaAndDefaults) {
  const auto s = parseSensorsYaml(kGood);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].id, 0);
  EXPECT_EQ(s[0].frame, "sensor_0");
  EXPECT_EQ(s[0].scan_topic, "/sensor_0/scan");
  EXPECT_TRUE(s[0].has_initial_pose);
  EXPECT_DOUBLE_EQ(s[0].initial_pose.x, 0.3);
  EXPECT_NEAR(s[0].initial_pose.yaw, deg2rad(-90), 1e-12);
  EXPECT_DOUBLE_EQ(s[0].sigma_xy, 0.5);
  EXPECT_DOUBLE_EQ(s[0].monitoring_range, 5.0);
  EXPECT_EQ(s[1].frame, "sensor_3");            // default frame
  EXPECT_EQ(s[1].scan_topic, "sensor_3/scan");  // default topic, relative
  EXPECT_DOUBLE_EQ(s[1].monitoring_range, 0.0);
}

TEST(SensorsYaml, MalformedNamesTheKey) {
  EXPECT_EQ(errorKey("sensors: 3"), "sensors");
  EXPECT_EQ(errorKey("foo: []"), "foo");  // unknown key (did you mean 'sensors'?)
  EXPECT_EQ(errorKey("sensors:\n  - frame: a\n"), "sensors[0].id");
  EXPECT_EQ(errorKey("sensors:\n  - id: zero\n"), "sensors[0].id");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_pose: {x: 1, y: 2, yaw_deg: north}\n"),
            "sensors[0].initial_pose.yaw_deg");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_pose: {x: 1, yaw_deg: 0}\n"),
            "sensors[0].initial_pose.y");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n  - id: 1\n"), "sensors[1].id");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    frame: /sensor_1\n"), "sensors[0].frame");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    frame: a\n  - id: 2\n    frame: a\n"),
            "sensors[1].frame");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_sigma: {xy: -1}\n"),
            "sensors[0].initial_sigma.xy");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    monitoring_range: .nan\n"),
            "sensors[0].monitoring_range");
  EXPECT_EQ(errorKey("sensors: [ {id: 1"), "(syntax)");
  // The message carries the bad value too.
  try {
    parseSensorsYaml("sensors:\n  - id: 1\n    initial_pose: {x: 1, y: 2, yaw_deg: north}\n",
                     "f.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("'north'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("f.yaml"), std::string::npos) << e.what();
  }
}

// Typos and radians never pass silently (regressions: "initial_pos:" meant "no guess", -1.5708 and
// 1570.8 degrees were accepted).
TEST(SensorsYaml, UnknownKeysAndImpossibleYawsAreErrors) {
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_pos: {x: 1, y: 2, yaw_deg: 0}\n"),
            "sensors[0].initial_pos");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_pose: {x: 1, y: 2, yaw: 0}\n"),
            "sensors[0].initial_pose.yaw");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_sigma: {xy: 1, yaw: 2}\n"),
            "sensors[0].initial_sigma.yaw");
  EXPECT_EQ(errorKey("sensor:\n  - id: 1\n"), "sensor");
  EXPECT_EQ(errorKey("sensors:\n  - id: 1\n    initial_pose: {x: 1, y: 2, yaw_deg: 1570.8}\n"),
            "sensors[0].initial_pose.yaw_deg");
  try {
    parseSensorsYaml("sensors:\n  - id: 1\n    initial_pos: {x: 1, y: 2, yaw_deg: 0}\n", "f.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'initial_pose'"), std::string::npos)
        << e.what();
  }
  // Radian-looking degrees are accepted with a warning (a real -1.5708 deg is possible).
  const auto s = parseSensorsYaml("sensors:\n  - id: 1\n    initial_pose: {x: 1, y: 2, yaw_deg: -1.5708}\n");
  EXPECT_NEAR(rad2deg(s[0].initial_pose.yaw), -1.5708, 1e-9);
}

TEST(SensorsYaml, MissingFileIsAConfigError) {
  EXPECT_THROW(loadSensorsYaml("/nonexistent/sensors.yaml"), ConfigError);
  // A relative path names the directory it was looked in (a roslaunch'ed node's is ROS_HOME).
  try {
    loadSensorsYaml("no_such_dir_here/sensors.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    char cwd[4096];
    ASSERT_NE(getcwd(cwd, sizeof cwd), nullptr);
    EXPECT_NE(std::string(e.what()).find("relative path, looked for in the working directory '" +
                                         std::string(cwd) + "'"),
              std::string::npos)
        << e.what();
  }
}

TEST(CalibrationYaml, RoundTrip) {
  Calibration c;
  CalibrationEntry e;
  e.id = 2;
  e.frame = "sensor_2";
  e.pose = {8.105, -6.43, deg2rad(179.5)};
  e.covariance << 1e-4, 2e-6, 0, 2e-6, 3e-4, 0, 0, 0, 1e-5;
  e.matched_cells = 123;
  e.slope_diff_deg = -0.25;
  e.state = SensorState::kConverged;
  c.sensors.push_back(e);
  CalibrationEntry u;
  u.id = 5;
  u.frame = "sensor_5";
  u.slope_diff_deg = std::nan("");
  c.sensors.push_back(u);
  const std::string dir = tmpDir();
  const std::string path = dir + "/calibration.yaml";
  saveCalibrationYaml(path, c);
  const Calibration back = loadCalibrationYaml(path);
  ASSERT_EQ(back.sensors.size(), 2u);
  EXPECT_EQ(back.frame_id, "map");
  EXPECT_EQ(back.sensors[0].id, 2);
  EXPECT_NEAR(back.sensors[0].pose.x, 8.105, 1e-9);
  EXPECT_NEAR(back.sensors[0].pose.yaw, deg2rad(179.5), 1e-9);
  EXPECT_NEAR(back.sensors[0].covariance(0, 1), 2e-6, 1e-15);
  EXPECT_EQ(back.sensors[0].matched_cells, 123);
  EXPECT_NEAR(back.sensors[0].slope_diff_deg, -0.25, 1e-6);
  EXPECT_EQ(back.sensors[0].state, SensorState::kConverged);
  EXPECT_TRUE(std::isnan(back.sensors[1].slope_diff_deg));
  EXPECT_EQ(back.sensors[1].state, SensorState::kUnseen);
  EXPECT_EQ(countEntries(dir), 1);  // no temporary file left behind
}

TEST(CalibrationYaml, MalformedNamesTheKey) {
  try {
    parseCalibrationYaml(
        "frame_id: map\nsensors:\n  - {id: 1, frame: s, pose: {x: 1, y: 2, yaw_deg: 0}, state: "
        "lost}\n");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "sensors[0].state");
  }
  try {
    parseCalibrationYaml(
        "frame_id: map\nsensors:\n  - {id: 1, frame: s, pose: {x: 1, y: 2, yaw_deg: 0}, "
        "covariance: [1, 2]}\n");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "sensors[0].covariance");
  }
}

TEST(AtomicWrite, ReplacesWholeFileAndKeepsOldOnFailure) {
  const std::string dir = tmpDir();
  const std::string path = dir + "/out.yaml";
  writeFileAtomic(path, "first\n");
  writeFileAtomic(path, "second\n");
  EXPECT_EQ(readFile(path), "second\n");
  EXPECT_EQ(countEntries(dir), 1);
  // A target that cannot be replaced (a non-empty directory): the write fails, names the
  // path, and leaves neither the old file's sibling nor a temporary behind.
  const std::string blocker = dir + "/blocked";
  ASSERT_EQ(::mkdir(blocker.c_str(), 0755), 0);
  std::ofstream(blocker + "/x") << "x";
  try {
    writeFileAtomic(blocker, "data");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("blocked"), std::string::npos);
  }
  EXPECT_EQ(countEntries(dir), 2);  // out.yaml and blocked/
  EXPECT_EQ(readFile(path), "second\n");
  EXPECT_THROW(writeFileAtomic("/nonexistent_dir/x.yaml", "x"), std::runtime_error);
}

TEST(CalibrationExports, LaunchAndUrdfCarryTheSamePoses) {
  Calibration c;
  CalibrationEntry a;
  a.id = 1;
  a.frame = "sensor_1";
  a.pose = {8.105, 0.5, deg2rad(-30.0)};
  a.state = SensorState::kConverged;
  CalibrationEntry u;
  u.id = 2;
  u.frame = "sensor_2";
  u.state = SensorState::kUnseen;
  c.sensors = {a, u};
  const std::string launch = calibrationToLaunch(c);
  // Parse the static_transform_publisher args back: x y z qx qy qz qw parent child.
  const auto at = launch.find("args=\"");
  ASSERT_NE(at, std::string::npos) << launch;
  std::istringstream args(launch.substr(at + 6, launch.find('"', at + 6) - at - 6));
  double x, y, z, qx, qy, qz, qw;
  std::string parent, child;
  ASSERT_TRUE(args >> x >> y >> z >> qx >> qy >> qz >> qw >> parent >> child);
  EXPECT_NEAR(x, 8.105, 1e-9);
  EXPECT_NEAR(y, 0.5, 1e-9);
  EXPECT_NEAR(2 * std::atan2(qz, qw), deg2rad(-30.0), 1e-9);
  EXPECT_NEAR(qx * qx + qy * qy + qz * qz + qw * qw, 1.0, 1e-9);
  EXPECT_EQ(parent, "map");
  EXPECT_EQ(child, "sensor_1");
  EXPECT_EQ(
      launch.find("static_transform_publisher", launch.find("static_transform_publisher") + 1),
      std::string::npos)
      << "the unseen sensor must not get a transform";
  const std::string urdf = calibrationToUrdf(c);
  EXPECT_NE(urdf.find("<parent link=\"map\"/>"), std::string::npos);
  EXPECT_NE(urdf.find("<child link=\"sensor_1\"/>"), std::string::npos);
  EXPECT_NE(urdf.find("rpy=\"0 0 " +
                      [] {
                        std::ostringstream o;
                        o << std::setprecision(10) << deg2rad(-30.0);
                        return o.str();
                      }()),
            std::string::npos)
      << urdf;
  EXPECT_EQ(urdf.find("sensor_2"), std::string::npos);
}
