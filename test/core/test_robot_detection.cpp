// The robot's body in a fixed sensor's scan: the footprint, its parser, the candidates.
#include <gtest/gtest.h>

#include <algorithm>
#include <stdexcept>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/core/robot_detection.h"

namespace ispace_mapshare {
namespace {

TEST(RobotFootprint, EdgeDistanceIsSignedAndEitherOrientationWorks) {
  const RobotFootprint ccw = RobotFootprint::pioneer3dx();
  std::vector<Point2> cw(ccw.polygon().rbegin(), ccw.polygon().rend());
  const RobotFootprint rev(cw);
  for (const RobotFootprint* f : {&ccw, &rev}) {
    EXPECT_NEAR(f->edgeDistance(0.2275 + 0.05, 0.0), 0.05, 1e-12);  // in front, outside
    EXPECT_NEAR(f->edgeDistance(0.2275 - 0.03, 0.0), -0.03, 1e-12);  // just inside the front
    EXPECT_NEAR(f->edgeDistance(0.0, -0.1905 - 0.02), 0.02, 1e-12);  // beside, outside
    EXPECT_NEAR(f->edgeDistance(-0.2275, 0.1), 0.0, 1e-12);          // on the back edge
    // Far along an edge's line, beyond the corner: the distance to the corner, not to the line.
    EXPECT_NEAR(f->edgeDistance(0.2275 + 1.0, 0.1905 + 0.001), std::hypot(1.0, 0.001), 1e-9);
  }
  EXPECT_NEAR(ccw.diameter(), std::hypot(0.455, 0.381), 1e-12);
  EXPECT_NEAR(ccw.radius(), 0.5 * std::hypot(0.455, 0.381), 1e-12);
}

TEST(RobotFootprint, MoveBaseStringsParseAndBadOnesAreNamed) {
  const RobotFootprint f = parseFootprintString(" [[-0.3, -0.2], [0.3,-0.2],[0.3, 0.2], [-0.3 ,0.2]] ");
  ASSERT_EQ(f.polygon().size(), 4u);
  EXPECT_DOUBLE_EQ(f.polygon()[1].x, 0.3);
  EXPECT_DOUBLE_EQ(f.polygon()[3].y, 0.2);
  for (const char* bad : {"", "[[0,0],[1,0]]", "[[0,0],[1,0],[1,1]", "[[0,0],[1,0],[x,1]]",
                          "[[0,0],[1,0],[1,1]] extra", "[[0,0],[0,0],[1,1]]",
                          "[[0,0],[1,1],[2,2]]"}) {
    EXPECT_THROW(parseFootprintString(bad), std::invalid_argument) << "'" << bad << "'";
  }
  try {
    parseFootprintString("[[0,0],[1,0];[1,1]]");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("character"), std::string::npos) << e.what();
  }
}

TEST(RobotCandidates, TheRobotIsOneCandidateOnItsOutlineAndTheWallsAreNone) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const LocalMap::ConstPtr map = synthetic::buildLocalMap(w, sensor, 30, 3, false);
  RobotDetectionParams p;
  // Nothing moves: no candidate at all.
  std::mt19937_64 rng(5);
  EXPECT_TRUE(extractRobotCandidates(simulateScan(w, sensor, synthetic::fixedSensorSpec(), &rng),
                                     *map, p)
                  .empty());
  const Pose2 robot{2.8, 1.2, deg2rad(30.0)};
  const std::vector<Segment> body = synthetic::robotBody(robot, p.footprint);
  const LaserScan2D scan =
      simulateScan(w, sensor, synthetic::fixedSensorSpec(), &rng, 7.0, nullptr, &body);
  const auto c = extractRobotCandidates(scan, *map, p);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_DOUBLE_EQ(c[0].stamp, 7.0);
  EXPECT_GE(c[0].points.size(), 20u);
  // Every return lies on the outline (range noise 1 cm).
  const Pose2 to_robot = robot.inverse().compose(sensor);
  for (const Point2& q : c[0].points) {
    const Point2 u = to_robot.transform(q);
    EXPECT_LT(std::abs(p.footprint.edgeDistance(u.x, u.y)), 0.04);
  }
}

TEST(RobotCandidates, TooBigOrTooSmallIsNotTheRobot) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const LocalMap::ConstPtr map = synthetic::buildLocalMap(w, sensor, 30, 3, false);
  RobotDetectionParams p;
  // A 1.5 m long cart: larger than the footprint's diameter.
  const std::vector<Segment> cart = synthetic::robotBody({3.0, 1.5, 0.0}, RobotFootprint::rectangle(1.5, 0.6));
  EXPECT_TRUE(extractRobotCandidates(
                  simulateScan(w, sensor, synthetic::fixedSensorSpec(), nullptr, 0, nullptr, &cart),
                  *map, p)
                  .empty());
  // A 3 cm pole: too few returns and too small.
  const std::vector<Circle> pole{{{2.5, 2.8}, 0.015}};
  EXPECT_TRUE(extractRobotCandidates(
                  simulateScan(w, sensor, synthetic::fixedSensorSpec(), nullptr, 0, &pole), *map, p)
                  .empty());
  // A bad scan gives none and does not throw.
  LaserScan2D bad;
  EXPECT_TRUE(extractRobotCandidates(bad, *map, p).empty());
}

TEST(RobotCandidateStore, ThinsEvenlyOverTheRun) {
  RobotCandidateStore store(100, 300);
  for (int k = 0; k < 2000; ++k) {
    RobotCandidate c;
    c.stamp = k;
    std::vector<RobotCandidate> v;
    if (k < 1000) v.push_back(c);  // the robot in view for the first half only
    store.add(k, std::move(v));
  }
  EXPECT_EQ(store.seen(), 2000u);
  const auto& stamps = store.scanStamps();
  ASSERT_GE(stamps.size(), 100u);
  ASSERT_LE(stamps.size(), 300u);
  EXPECT_GT(stamps.back(), 1900.0);  // scans without a candidate are kept too
  for (size_t k = 1; k < stamps.size(); ++k) EXPECT_DOUBLE_EQ(stamps[k] - stamps[k - 1], stamps[1] - stamps[0]);
  // Every candidate kept belongs to a scan kept.
  for (const auto& c : store.candidates())
    EXPECT_TRUE(std::binary_search(stamps.begin(), stamps.end(), c.stamp)) << c.stamp;
  const auto& kept = store.candidates();
  ASSERT_GE(kept.size(), 50u);
  ASSERT_LE(kept.size(), 100u);
  EXPECT_DOUBLE_EQ(kept.front().stamp, 0.0);
  EXPECT_GT(kept.back().stamp, 900.0);  // the end of the robot's stay is kept too
  const double step = kept[1].stamp - kept[0].stamp;
  for (size_t k = 1; k < kept.size(); ++k) EXPECT_DOUBLE_EQ(kept[k].stamp - kept[k - 1].stamp, step);
}

TEST(RobotCandidateStore, EveryKthScanKeepsWholeScans) {
  const std::vector<double> stamps{0, 1, 2, 3, 4, 5, 6};
  std::vector<RobotCandidate> cands(5);
  const double at[5] = {0, 1, 1, 3, 6};  // two candidates in scan 1, none in scans 2, 4, 5
  for (int k = 0; k < 5; ++k) cands[k].stamp = at[k];
  std::vector<double> ks;
  std::vector<RobotCandidate> kc;
  everyKthScan(stamps, cands, 3, ks, kc);
  EXPECT_EQ(ks, (std::vector<double>{0, 3, 6}));
  ASSERT_EQ(kc.size(), 3u);
  EXPECT_EQ(kc[1].stamp, 3.0);
  everyKthScan(stamps, cands, 0, ks, kc);  // 0 is 1: everything
  EXPECT_EQ(ks.size(), 7u);
  EXPECT_EQ(kc.size(), 5u);
}

}  // namespace
}  // namespace ispace_mapshare

namespace ispace_mapshare {
namespace {
TEST(RobotFootprint, AViewerSeesOnlyTheSidesThatFaceIt) {
  const RobotFootprint fp = RobotFootprint::rectangle(0.455, 0.381);
  const Point2 above{0.0, 3.0}, inside{0.0, 0.0};
  // A return on the far side (y = -w/2) fits the outline, but not the side the viewer sees.
  EXPECT_NEAR(fp.edgeDistance(0.0, -0.1905), 0.0, 1e-9);
  EXPECT_NEAR(fp.edgeDistance(0.0, -0.1905, &above), -0.381, 1e-9);
  EXPECT_NEAR(fp.edgeDistance(0.05, 0.1905, &above), 0.0, 1e-9);  // the near side: unchanged
  EXPECT_NEAR(fp.edgeDistance(0.0, 0.3, &above), 0.1095, 1e-9);
  EXPECT_NEAR(fp.edgeDistance(0.0, -0.1905, &inside), 0.0, 1e-9);  // none faces it: all count
}
}  // namespace
}  // namespace ispace_mapshare
