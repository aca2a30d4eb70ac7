// Conversions built by hand, including NaN / Inf ranges and bad grids.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "ispace_mapshare/core/local_map_builder.h"
#include "ispace_mapshare/sim/world.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/visualization.h"

using namespace ispace_mapshare;

TEST(Conversions, LaserScanRoundTripKeepsNaNAndInf) {
  sensor_msgs::LaserScan m;
  m.header.frame_id = "laser";
  m.header.stamp = ros::Time(12.5);
  m.angle_min = -1.0f;
  m.angle_increment = 0.5f;
  m.angle_max = 1.0f;
  m.range_min = 0.1f;
  m.range_max = 10.0f;
  m.ranges = {1.0f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
              2.0f, 3.0f};
  const LaserScan2D s = ros_conv::fromROS(m);
  EXPECT_EQ(validateScan(s), ScanError::kOk);
  EXPECT_DOUBLE_EQ(s.stamp, 12.5);
  EXPECT_TRUE(std::isnan(s.ranges[1]));
  EXPECT_TRUE(std::isinf(s.ranges[2]));
  EXPECT_EQ(scanToPoints(s).size(), 3u);
  const sensor_msgs::LaserScan back = ros_conv::toROS(s, "laser", m.header.stamp);
  EXPECT_EQ(back.ranges.size(), 5u);
  EXPECT_TRUE(std::isnan(back.ranges[1]));
  m.ranges.push_back(1.0f);
  m.ranges.push_back(1.0f);
  EXPECT_EQ(validateScan(ros_conv::fromROS(m)), ScanError::kSizeMismatch);
}

TEST(Conversions, PosesAndBadQuaternions) {
  const Pose2 p{1.0, -2.0, 2.5};
  Pose2 q;
  ASSERT_TRUE(ros_conv::fromPoseMsg(ros_conv::toPoseMsg(p), q));
  EXPECT_NEAR(q.yaw, 2.5, 1e-12);
  geometry_msgs::Pose bad = ros_conv::toPoseMsg(p);
  bad.orientation.w = 3.0;  // denormalised
  EXPECT_FALSE(ros_conv::fromPoseMsg(bad, q));
  bad.orientation.w = std::nan("");
  EXPECT_FALSE(ros_conv::fromPoseMsg(bad, q));
}

TEST(Conversions, LocalMapThroughOccupancyGrid) {
  World2D w;
  w.addBox(0, 0, 6, 6);
  LocalMapBuilder b;
  for (int k = 0; k < 10; ++k) {
    LaserSpec spec;
    spec.noise_sigma = 0.0;
    b.insertScan(simulateScan(w, {}, spec, nullptr));
  }
  const auto m = b.build();
  const auto g = ros_conv::toOccupancyGrid(*m, "sensor_0", ros::Time(1));
  EXPECT_EQ(g.header.frame_id, "sensor_0");
  const auto back = ros_conv::fromOccupancyGrid(g, LocalMapBuilderParams::staticDefaults());
  EXPECT_EQ(back->width(), m->width());
  // The walls survive (static cells within one of each other).
  EXPECT_NEAR(static_cast<double>(back->staticCells().size()),
              static_cast<double>(m->staticCells().size()), 0.05 * m->staticCells().size());
  nav_msgs::OccupancyGrid bad = g;
  bad.data.pop_back();
  EXPECT_THROW(ros_conv::fromOccupancyGrid(bad), std::invalid_argument);
  bad = g;
  bad.info.origin.orientation.z = 0.3;
  EXPECT_THROW(ros_conv::fromOccupancyGrid(bad), std::invalid_argument);
  bad = g;
  bad.info.resolution = 0.0f;
  EXPECT_THROW(ros_conv::fromOccupancyGrid(bad), std::invalid_argument);
}

// A local map that crossed the network compares exactly as the original (one code path).
TEST(Conversions, LocalMapDataIsLossless) {
  World2D w;
  w.addBox(0, 0, 6, 6);
  w.addCircle({1.0, 1.2}, 0.3);
  LocalMapBuilder b;
  std::mt19937_64 rng(3);
  for (int k = 0; k < 15; ++k) b.insertScan(simulateScan(w, {0.2, -0.4, 0.3}, LaserSpec{}, &rng));
  const auto m = b.build();
  const auto msg = ros_conv::toLocalMapMsg(*m, "sensor_3", ros::Time(5), 15);
  EXPECT_EQ(msg.header.frame_id, "sensor_3");
  EXPECT_EQ(msg.scans, 15u);
  const auto back = ros_conv::fromLocalMapMsg(msg);
  ASSERT_EQ(back->staticCells().size(), m->staticCells().size());
  for (size_t k = 0; k < m->staticCells().size(); ++k) {
    EXPECT_EQ(back->staticCells()[k].index, m->staticCells()[k].index);
    EXPECT_EQ(back->staticCells()[k].centroid.x, m->staticCells()[k].centroid.x);
    EXPECT_EQ(back->staticCells()[k].normal.y, m->staticCells()[k].normal.y);
  }
  EXPECT_EQ(back->representativePoints().p1.x, m->representativePoints().p1.x);
  EXPECT_EQ(back->representativePoints().cell2, m->representativePoints().cell2);
  EXPECT_EQ(back->hitsData(), m->hitsData());
  auto bad = msg;
  bad.hits.pop_back();
  EXPECT_THROW(ros_conv::fromLocalMapMsg(bad), std::invalid_argument);
  bad = msg;
  bad.resolution = 0.0;
  EXPECT_THROW(ros_conv::fromLocalMapMsg(bad), std::invalid_argument);
  bad = msg;
  bad.width = 0;
  EXPECT_THROW(ros_conv::fromLocalMapMsg(bad), std::invalid_argument);
}

TEST(Conversions, TermInputsRoundTripThroughSensorEstimate) {
  SharedSensor s;
  s.id = 4;
  s.pose = {1.0, -2.0, 0.7};
  s.confidence = 0.25;
  s.slope_term = false;
  s.range = 4.5;
  ispace_mapshare::SensorEstimate m;
  m.id = 4;
  ros_conv::termSensorToMsg(&s, 9.0, m);
  SharedSensor back;
  ASSERT_TRUE(ros_conv::termSensorFromMsg(m, nullptr, back));
  EXPECT_EQ(back.id, 4);
  EXPECT_NEAR(poseError(back.pose, s.pose).xy, 0.0, 1e-12);
  EXPECT_NEAR(poseError(back.pose, s.pose).yaw, 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(back.confidence, 0.25);
  EXPECT_FALSE(back.slope_term);
  EXPECT_DOUBLE_EQ(back.range, 4.5);
  // A sensor out of the term: confidence 0, its configured range.
  ros_conv::termSensorToMsg(nullptr, 9.0, m);
  ASSERT_TRUE(ros_conv::termSensorFromMsg(m, nullptr, back));
  EXPECT_DOUBLE_EQ(back.confidence, 0.0);
  EXPECT_DOUBLE_EQ(back.range, 9.0);
  m.term_confidence = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ros_conv::termSensorFromMsg(m, nullptr, back));
}

TEST(Visualization, SearchModesAreArrowsAtEachPoseAndNoPoseDeletes) {
  std_msgs::Header h;
  h.frame_id = "map";
  const std::vector<Pose2> modes{{1.0, 2.0, 0.0}, {-3.0, 0.5, kPi / 2}};
  const visualization_msgs::Marker m = viz::candidatePoses(h, 7, modes);
  EXPECT_EQ(m.ns, "search_modes");
  EXPECT_EQ(m.id, 7);
  EXPECT_EQ(m.action, visualization_msgs::Marker::ADD);
  ASSERT_EQ(m.points.size(), 12u);  // 3 lines of 2 points per pose
  // The first pose's shaft from the pose along its x axis, the second's along +y.
  EXPECT_DOUBLE_EQ(m.points[0].x, 1.0);
  EXPECT_DOUBLE_EQ(m.points[1].x, 1.5);
  EXPECT_NEAR(m.points[7].x, -3.0, 1e-12);
  EXPECT_NEAR(m.points[7].y, 1.0, 1e-12);
  const visualization_msgs::Marker none = viz::candidatePoses(h, 7, {});
  EXPECT_EQ(none.action, visualization_msgs::Marker::DELETE);
  EXPECT_TRUE(none.points.empty());
}
