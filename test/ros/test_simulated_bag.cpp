// The simulator's bag opens with the rosbag C++ API and has the layout of a real recording.
#include <geometry_msgs/PoseStamped.h>
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <tf2_msgs/TFMessage.h>

#include <unistd.h>

#include <cstdlib>
#include <map>
#include <string>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/ros/conversions.h"

namespace {
const std::string kOut = "/tmp/ispace_mapshare_test_bag_" + std::to_string(getpid());

class SimulatedBag : public ::testing::Test {
 protected:
  static void TearDownTestSuite() { std::system(("rm -rf " + kOut).c_str()); }
  static void SetUpTestSuite() {
    std::system(("rm -rf " + kOut).c_str());
    const std::string cmd =
        std::string(MAPSHARE_SIMULATE) + " --scenario " + ISPACE_MAPSHARE_SOURCE_DIR +
        "/config/scenarios/paper_corridor.yaml --seed 2 --robot-rate 5 --sensor-rate 2 --out " +
        kOut + " > /dev/null";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
};
}  // namespace

TEST_F(SimulatedBag, TopicsCountsAndFrames) {
  rosbag::Bag bag(kOut + "/scenario.bag", rosbag::bagmode::Read);
  rosbag::View view(bag);
  std::map<std::string, int> count;
  std::map<std::string, std::string> frame;
  int static_msgs = 0;
  bool laser_static = false;
  for (const rosbag::MessageInstance& m : view) {
    ++count[m.getTopic()];
    if (auto s = m.instantiate<sensor_msgs::LaserScan>()) {
      frame[m.getTopic()] = s->header.frame_id;
      EXPECT_EQ(ispace_mapshare::validateScan(ispace_mapshare::ros_conv::fromROS(*s)),
                ispace_mapshare::ScanError::kOk);
      EXPECT_EQ(s->header.stamp, m.getTime());
    } else if (auto t = m.instantiate<tf2_msgs::TFMessage>()) {
      for (const auto& tr : t->transforms) {
        if (m.getTopic() == "/tf_static") {
          ++static_msgs;
          laser_static = tr.header.frame_id == "base_link" && tr.child_frame_id == "laser";
        } else {
          EXPECT_EQ(tr.header.frame_id, "odom");
          EXPECT_EQ(tr.child_frame_id, "base_link");
        }
      }
    } else if (auto p = m.instantiate<geometry_msgs::PoseStamped>()) {
      EXPECT_EQ(p->header.frame_id, "map");
    }
  }
  EXPECT_EQ(static_msgs, 1);
  EXPECT_TRUE(laser_static);
  // 83.5 s of simulation: 5 Hz robot laser, 2 Hz fixed sensors, 50 Hz odometry.
  EXPECT_NEAR(count["/scan"], 83.5 * 5, 3);
  EXPECT_EQ(count["/ground_truth/pose"], count["/scan"]);
  EXPECT_NEAR(count["/tf"], 83.5 * 50, 3);
  for (int i = 0; i < 4; ++i) {
    const std::string topic = "/sensor_" + std::to_string(i) + "/scan";
    EXPECT_NEAR(count[topic], 83.5 * 2, 2) << topic;
    EXPECT_EQ(frame[topic], "sensor_" + std::to_string(i));
  }
  EXPECT_EQ(frame["/scan"], "laser");
  // /tf_static latched, as a recorded bag's: `rosbag play` latches it for late subscribers.
  for (const rosbag::ConnectionInfo* c : view.getConnections()) {
    const bool latched = c->header && c->header->count("latching") &&
                         c->header->at("latching") == "1";
    EXPECT_EQ(latched, c->topic == "/tf_static") << c->topic;
  }
}

TEST_F(SimulatedBag, SidecarsLoad) {
  const auto sensors = ispace_mapshare::loadSensorsYaml(kOut + "/sensors.yaml");
  ASSERT_EQ(sensors.size(), 4u);
  EXPECT_NEAR(sensors[1].initial_pose.x, 8.4, 1e-9);
  EXPECT_EQ(sensors[1].scan_topic, "/sensor_1/scan");
  const std::string gt = ispace_mapshare::readFile(kOut + "/ground_truth.yaml");
  EXPECT_NE(gt.find("{id: 2, pose: {x: 8.105, y: -6.43"), std::string::npos) << gt;
  const std::string tum = ispace_mapshare::readFile(kOut + "/ground_truth.tum");
  EXPECT_EQ(std::count(tum.begin(), tum.end(), '\n'), 418);
}

TEST(SimulateTool, BadArgumentsFailWithUsage) {
  EXPECT_NE(std::system((std::string(MAPSHARE_SIMULATE) + " --out /tmp/x 2>/dev/null").c_str()), 0);
  EXPECT_NE(std::system((std::string(MAPSHARE_SIMULATE) +
                         " --scenario /nonexistent.yaml --out /tmp/x 2>/dev/null")
                            .c_str()),
            0);
}
