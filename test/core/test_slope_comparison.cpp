#include <gtest/gtest.h>

#include <cmath>

#include "ispace_mapshare/core/slope_comparison.h"
#include "synthetic_scene.h"

using namespace ispace_mapshare;

namespace {
struct Scene {
  World2D world = synthetic::lShapedRoom();
  Pose2 sensor{0.3, 0.3, deg2rad(45)};
  LocalMap::ConstPtr map = synthetic::buildLocalMap(world, sensor, 30, 11, false);
};
}  // namespace

TEST(SlopeComparison, RecoversKnownYawOffset) {
  Scene sc;
  ASSERT_TRUE(sc.map->representativePoints().valid);
  std::mt19937_64 rng(5);
  // Robot poses from which both representative points (on the walls x = 0 and y = 0) are in view.
  for (const Pose2 robot : {Pose2{1.5, 2.5, kPi}, Pose2{1.0, 1.5, deg2rad(160)}, Pose2{0.8, 3.5, deg2rad(-120)}}) {
    const auto world = synthetic::robotScanWorld(sc.world, robot, rng);
    for (double off_deg : {5.0, -5.0}) {
      // A sensor pose whose yaw is too large by off: the scan appears rotated by -off.
      const Pose2 wrong{sc.sensor.x, sc.sensor.y, sc.sensor.yaw + deg2rad(off_deg)};
      std::vector<Point2> local;
      transformPoints(wrong.inverse(), world, local);
      const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
      ASSERT_TRUE(r.ok()) << toString(r.status);
      EXPECT_NEAR(rad2deg(r.diff), off_deg, 0.5) << "robot at " << robot.x << "," << robot.y;
    }
  }
}

TEST(SlopeComparison, ZeroOffsetGivesZero) {
  Scene sc;
  std::mt19937_64 rng(6);
  const auto world = synthetic::robotScanWorld(sc.world, {1.5, 2.5, kPi}, rng);
  std::vector<Point2> local;
  transformPoints(sc.sensor.inverse(), world, local);
  const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(rad2deg(r.diff), 0.0, 0.5);
}

TEST(SlopeComparison, RepresentativePointOutOfViewIsAWrongPairing) {
  // From here the near representative point is in the robot's blind wedge: the nearest scan
  // point lies on another part of the wall and the paper's comparison reads a false slope. This
  // is what the matched-cell evaluation (Fig. 5(3)) must catch; the test pins the behaviour.
  Scene sc;
  std::mt19937_64 rng(6);
  const auto world = synthetic::robotScanWorld(sc.world, {2.0, 1.0, 0.3}, rng);
  std::vector<Point2> local;
  transformPoints(sc.sensor.inverse(), world, local);
  const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
  ASSERT_TRUE(r.ok());
  EXPECT_GT(r.assoc_dist2, 0.5);
  EXPECT_GT(std::fabs(rad2deg(r.diff)), 3.0);
}

TEST(SlopeComparison, DegenerateCasesGiveNoMeasurementNotNaN) {
  RepresentativePoints rep;
  EXPECT_EQ(compareSlope(rep, {{1, 1}}).status, SlopeStatus::kNoRepresentativePoints);
  rep.valid = true;
  rep.p1 = {3, 0};
  rep.p2 = {1, 0};
  EXPECT_EQ(compareSlope(rep, {}).status, SlopeStatus::kNoScanPointNear);
  // Nothing within the association distance.
  EXPECT_EQ(compareSlope(rep, {{20, 20}, {21, 20}}).status, SlopeStatus::kNoScanPointNear);
  // Both representative points pair with the same scan point.
  const SlopeResult one = compareSlope(rep, {{2, 0}});
  EXPECT_EQ(one.status, SlopeStatus::kDegenerate);
  EXPECT_FALSE(std::isnan(one.diff));
  // Coincident representative points.
  rep.p2 = rep.p1;
  EXPECT_EQ(compareSlope(rep, {{3, 0}, {1, 0}}).status, SlopeStatus::kNoRepresentativePoints);
}

TEST(SlopeComparison, HandComputedAngle) {
  RepresentativePoints rep;
  rep.valid = true;
  rep.p1 = {0, 0};
  rep.p2 = {2, 0};
  // Scan line through (0,0.1) and (2,0.3): slope atan(0.1) -> map minus scan = -5.71 deg.
  SlopeComparisonParams p;
  p.iterations = 1;
  const SlopeResult r = compareSlope(rep, {{0, 0.1}, {2, 0.3}, {5, 5}}, p);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r.diff, -std::atan2(0.2, 2.0), 1e-12);
  EXPECT_NEAR(r.assoc_dist1, 0.1, 1e-12);
  EXPECT_NEAR(r.assoc_dist2, 0.3, 1e-12);
}
