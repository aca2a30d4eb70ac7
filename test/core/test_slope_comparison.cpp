#include <gtest/gtest.h>

#include <cmath>

#include "ispace_mapshare/core/comparison.h"
#include "ispace_mapshare/core/slope_comparison.h"
#include "fixtures/synthetic_scene.h"

using namespace ispace_mapshare;

namespace {
struct Scene {
  World2D world = synthetic::lShapedRoom();
  Pose2 sensor{0.3, 0.3, deg2rad(45)};
  LocalMap::ConstPtr map = synthetic::buildLocalMap(world, sensor, 30, 11, false);

  // Whether the robot laser (270 deg, 5 m) at \a robot sees the world point \a q directly.
  bool visible(const Pose2& robot, const Point2& q) const {
    const double d = std::hypot(q.x - robot.x, q.y - robot.y);
    const double a = std::atan2(q.y - robot.y, q.x - robot.x);
    if (d > 4.8 || std::fabs(wrapAngle(a - robot.yaw)) > deg2rad(130)) return false;
    return world.raycast({robot.x, robot.y}, a, 10.0) > d - 0.15;
  }
  // Robot poses on a grid over the room, filtered by how many representative points they see.
  std::vector<Pose2> robotPoses(int seen) const {
    const Point2 p1 = sensor.transform(map->representativePoints().p1);
    const Point2 p2 = sensor.transform(map->representativePoints().p2);
    std::vector<Pose2> out;
    for (double x = 0.6; x < 7.6; x += 0.7)
      for (double y = 0.6; y < 7.6; y += 0.7)
        for (double yaw = -kPi; yaw < kPi; yaw += kPi / 3) {
          if (x > 4.0 && y > 4.0) continue;  // outside the L
          const Pose2 r{x, y, yaw};
          if (std::hypot(x - 2.0, y - 2.0) < 0.5 || std::hypot(x - 6.5, y - 1.0) < 0.8) continue;
          if (visible(r, p1) + visible(r, p2) == seen) out.push_back(r);
        }
    return out;
  }
};
}  // namespace

TEST(SlopeComparison, RecoversKnownYawOffset) {
  Scene sc;
  ASSERT_TRUE(sc.map->representativePoints().valid);
  std::mt19937_64 rng(5);
  // Robot poses from which both representative points are in view.
  const auto poses = sc.robotPoses(2);
  ASSERT_GE(poses.size(), 10u);
  int n = 0, within = 0;
  std::string log;
  for (size_t k = 0; k < poses.size(); k += std::max<size_t>(1, poses.size() / 16)) {
    const Pose2 robot = poses[k];
    const auto world = synthetic::robotScanWorld(sc.world, robot, rng);
    for (double off_deg : {5.0, -5.0}) {
      // A sensor pose whose yaw is too large by off: the scan appears rotated by -off.
      const Pose2 wrong{sc.sensor.x, sc.sensor.y, sc.sensor.yaw + deg2rad(off_deg)};
      std::vector<Point2> local;
      transformPoints(wrong.inverse(), world, local);
      const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
      ASSERT_TRUE(r.ok()) << toString(r.status);
      const double err = std::fabs(rad2deg(r.diff) - off_deg);
      ++n;
      within += err <= 0.5;
      EXPECT_LT(err, 1.0) << "robot at " << robot.x << "," << robot.y;
      log += std::to_string(err) + " ";
    }
  }
  // Discrete beams and cell centroids leave a few tenths of a degree in unlucky geometry.
  EXPECT_GE(within, n * 9 / 10) << log;
}

TEST(SlopeComparison, ZeroOffsetGivesZero) {
  Scene sc;
  std::mt19937_64 rng(6);
  const auto poses = sc.robotPoses(2);
  ASSERT_FALSE(poses.empty());
  const auto world = synthetic::robotScanWorld(sc.world, poses.front(), rng);
  std::vector<Point2> local;
  transformPoints(sc.sensor.inverse(), world, local);
  const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(rad2deg(r.diff), 0.0, 0.5);
  EXPECT_LT(r.final_assoc_dist, 0.1);
}

TEST(SlopeComparison, RepresentativePointOutOfViewIsAWrongPairing) {
  // From these poses one representative point is out of the robot's view: the nearest scan
  // point lies on another structure and the paper's comparison pairs wrongly. The pairing
  // distance that remains after rotation compensation exposes it (the filter then treats the
  // slope as unmeasured, and the matched-cell evaluation of Fig. 5(3) decides).
  Scene sc;
  std::mt19937_64 rng(6);
  int wrong = 0, flagged = 0;
  const auto poses = sc.robotPoses(1);
  ASSERT_GE(poses.size(), 10u);
  for (const Pose2& robot : poses) {
    const auto world = synthetic::robotScanWorld(sc.world, robot, rng);
    std::vector<Point2> local;
    transformPoints(sc.sensor.inverse(), world, local);
    const SlopeResult r = compareSlope(sc.map->representativePoints(), local);
    if (!r.ok() || std::fabs(rad2deg(r.diff)) < 1.0) continue;
    ++wrong;
    flagged += r.final_assoc_dist > 0.3;
  }
  ASSERT_GT(wrong, 5);
  EXPECT_GE(flagged, wrong * 8 / 10) << flagged << " of " << wrong << " wrong pairings flagged";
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

// The one comparison likelihood: count_only is the matched-cell count alone, the full
// comparison adds the robust slope term and penalises conflicts.
TEST(Comparison, CountOnlyIsTheMatchedCountAndTheFullOneAddsTheSlope) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 sensor{0.3, 0.3, 0.7};
  const auto map = synthetic::buildLocalMap(w, sensor, 40, 3, false);
  std::mt19937_64 rng(5);
  const auto world = synthetic::robotScanWorld(w, {2.0, 2.0, 0.3}, rng);
  std::vector<Point2> local;
  transformPoints(sensor.inverse(), world, local);
  ComparisonParams p;
  p.match_weight = 10.0;
  const Comparison full = compareScan(*map, local, p);
  ASSERT_TRUE(full.slope.ok());
  EXPECT_NEAR(full.loglik, slopeLogLikelihood(full.slope, p) +
                               10.0 * correspondenceScore(full.cells, local.size(), 1.0), 1e-9);
  p.count_only = true;
  const Comparison count = compareScan(*map, local, p);
  EXPECT_FALSE(count.slope.ok());
  EXPECT_EQ(count.cells.matched_points, full.cells.matched_points);
  EXPECT_NEAR(count.loglik, 10.0 * full.cells.matched_points / double(local.size()), 1e-9);
  // The slope term: Gaussian near zero, floored for outliers, a miss for a wrong pairing.
  p.count_only = false;
  SlopeResult s = full.slope;
  s.final_assoc_dist = 0.0;
  s.diff = 0.0;
  EXPECT_DOUBLE_EQ(slopeLogLikelihood(s, p), 0.0);
  s.diff = p.slope_sigma;
  EXPECT_NEAR(slopeLogLikelihood(s, p), -0.5, 1e-12);
  s.diff = 1.0;
  EXPECT_DOUBLE_EQ(slopeLogLikelihood(s, p), p.slope_outlier_loglik);
  s.final_assoc_dist = p.slope_max_pairing_distance + 0.01;
  EXPECT_DOUBLE_EQ(slopeLogLikelihood(s, p), p.slope_miss_loglik);
}

TEST(Geometry, WeightedPoseMeanIsCircularInYaw) {
  const std::vector<Pose2> poses{{0, 0, kPi - 0.1}, {2, 0, -kPi + 0.1}, {1, 3, kPi}};
  Eigen::Matrix3d C;
  const Pose2 m = weightedPoseMean(poses, {1.0, 1.0, 0.0}, &C);
  EXPECT_NEAR(m.x, 1.0, 1e-12);
  EXPECT_NEAR(m.y, 0.0, 1e-12);
  EXPECT_NEAR(std::fabs(m.yaw), kPi, 1e-9);  // not 0: the mean of +-(pi - 0.1) wraps
  EXPECT_NEAR(C(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(C(2, 2), 0.01, 1e-9);
}
