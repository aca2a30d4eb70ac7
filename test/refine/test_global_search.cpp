// The global search: a known pose on a hand-built map, ambiguous on a symmetric one.
#include <gtest/gtest.h>

#include <limits>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/global_search.h"

namespace ispace_mapshare {
namespace {

std::vector<Point2> staticPoints(const World2D& w, const Pose2& sensor) {
  const LocalMap::ConstPtr m = synthetic::buildLocalMap(w, sensor, 20, 7, false);
  std::vector<Point2> pts;
  for (const StaticCell& c : m->staticCells()) pts.push_back(c.centroid);
  return pts;
}

TEST(GlobalSearch, FindsASensorWithoutAGuess) {
  const World2D w = synthetic::lShapedRoom();
  const GridMap map = synthetic::rasterise(w, 0.05);
  for (const Pose2 truth : {Pose2{6.0, 2.2, 2.0}, Pose2{1.5, 6.0, -1.0}, Pose2{3.0, 1.0, 0.3}}) {
    const GlobalSearchResult r = globalSearch(map, staticPoints(w, truth));
    ASSERT_TRUE(r.best.found);
    const PoseError e = poseError(r.best.pose, truth);
    EXPECT_LT(e.xy, 0.08) << truth.x << "," << truth.y;
    EXPECT_LT(rad2deg(e.yaw), 1.5) << truth.x << "," << truth.y;
    EXPECT_GT(r.best.score, 0.7);
    EXPECT_FALSE(r.ambiguous(0.05)) << r.best.score << " vs " << r.second.score;
  }
}

TEST(GlobalSearch, ScoresAnyPoseOnTheSearchsTerms) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 truth{6.0, 2.2, 2.0};
  const std::vector<Point2> pts = staticPoints(w, truth);
  const GridMap grid = synthetic::rasterise(w, 0.05);
  const GlobalSearchMap map(grid);
  const GlobalSearchResult r = map.search(pts);
  ASSERT_TRUE(r.best.found);
  EXPECT_EQ(r.best.pose.x, globalSearch(grid, pts).best.pose.x);  // the same search
  // The lattice's best and the truth score alike; 0.5 m or 20 deg off, far less; off the map, 0.
  EXPECT_NEAR(map.score(pts, r.best.pose), r.best.score, 1e-6);
  EXPECT_GT(map.score(pts, truth), 0.9 * r.best.score);
  EXPECT_LT(map.score(pts, {truth.x - 0.4, truth.y + 0.4, truth.yaw}), 0.6 * r.best.score);
  EXPECT_LT(map.score(pts, {truth.x, truth.y, truth.yaw + deg2rad(20)}), 0.6 * r.best.score);
  EXPECT_EQ(map.score(pts, {1e12, -1e12, 0.0}), 0.0);
  EXPECT_EQ(map.score(pts, {std::nan(""), 0.0, 0.0}), 0.0);
  EXPECT_EQ(GlobalSearchMap(GridMap{}).score(pts, truth), 0.0);
  EXPECT_TRUE(GlobalSearchMap(GridMap{}).empty());
  EXPECT_FALSE(map.empty());
  EXPECT_FALSE(GlobalSearchMap(GridMap{}).search(pts).best.found);
}

TEST(GlobalSearch, ASymmetricRoomIsAmbiguous) {
  World2D w;  // a plain 6 x 4 m rectangle: a sensor in it fits as well turned by 180 deg
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  const GridMap map = synthetic::rasterise(w, 0.05);
  const Pose2 truth{2.0, 1.5, 0.4};
  const GlobalSearchResult r = globalSearch(map, staticPoints(w, truth));
  ASSERT_TRUE(r.best.found);
  ASSERT_TRUE(r.second.found);
  EXPECT_TRUE(r.ambiguous(0.05)) << r.best.score << " vs " << r.second.score;
  // The two modes: the truth and its image through the room's centre.
  const Pose2 image{6.0 - truth.x, 4.0 - truth.y, wrapAngle(truth.yaw + kPi)};
  const double d1 = std::min(poseError(r.best.pose, truth).xy, poseError(r.best.pose, image).xy);
  const double d2 =
      std::min(poseError(r.second.pose, truth).xy, poseError(r.second.pose, image).xy);
  EXPECT_LT(d1, 0.1);
  EXPECT_LT(d2, 0.1);
  // One of each: the second is the other mode, not a neighbour of the best.
  EXPECT_GT(poseError(r.best.pose, r.second.pose).xy, 1.0);
  EXPECT_NEAR(r.second.score, r.best.score, 0.05 * r.best.score);
}

TEST(GlobalSearch, AWindowSearchesOnlyInsideIt) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 truth{6.0, 2.2, 2.0};
  const std::vector<Point2> pts = staticPoints(w, truth);
  const GlobalSearchMap map(synthetic::rasterise(w, 0.05));
  // Around the truth: found, as the whole search finds it.
  SearchWindow near{{truth.x + 0.3, truth.y - 0.2, truth.yaw + deg2rad(4.0)}, 0.5, deg2rad(8.0)};
  const GlobalSearchResult r = map.search(pts, near);
  ASSERT_TRUE(r.best.found);
  EXPECT_LT(poseError(r.best.pose, truth).xy, 0.08);
  EXPECT_LT(rad2deg(poseError(r.best.pose, truth).yaw), 1.5);
  EXPECT_LT(r.evaluated, map.search(pts).evaluated);
  // A window 2 m and 30 deg away: its best lies inside it, and scores less.
  SearchWindow far{{truth.x - 2.0, truth.y, truth.yaw + deg2rad(30.0)}, 0.5, deg2rad(5.0)};
  const GlobalSearchResult f = map.search(pts, far);
  ASSERT_TRUE(f.best.found);
  EXPECT_LE(std::abs(f.best.pose.x - far.center.x), 0.5 + 0.05);
  EXPECT_LE(std::abs(f.best.pose.y - far.center.y), 0.5 + 0.05);
  EXPECT_LE(std::abs(wrapAngle(f.best.pose.yaw - far.center.yaw)), deg2rad(5.0) + deg2rad(2.0));
  EXPECT_LT(f.best.score, r.best.score - 0.2);
  // A floor the window's best does not reach: nothing found, at a fraction of the cost; one it
  // reaches: the same best.
  SearchWindow floor_far = far;
  floor_far.min_score = r.best.score;
  const GlobalSearchResult none = map.search(pts, floor_far);
  EXPECT_FALSE(none.best.found);
  EXPECT_FALSE(none.second.found);
  EXPECT_LT(none.evaluated, f.evaluated / 2);
  SearchWindow floor_near = near;
  floor_near.min_score = 0.5 * r.best.score;
  const GlobalSearchResult same = map.search(pts, floor_near);
  ASSERT_TRUE(same.best.found);
  EXPECT_EQ(same.best.pose.x, r.best.pose.x);
  EXPECT_EQ(same.best.pose.yaw, r.best.pose.yaw);
  EXPECT_EQ(same.second.score, r.second.score);
  // The second mode only as far down as the ambiguity test needs: found when it is as strong as
  // that, not found (and not searched for) when it is weaker.
  SearchWindow upto = near;
  upto.second_fraction = r.second.score / r.best.score - 0.01;
  EXPECT_EQ(map.search(pts, upto).second.score, r.second.score);
  upto.second_fraction = r.second.score / r.best.score + 0.01;
  const GlobalSearchResult cut = map.search(pts, upto);
  EXPECT_FALSE(cut.second.found);
  EXPECT_LT(cut.evaluated, r.evaluated);
  // A window that is not finite finds nothing.
  SearchWindow bad = near;
  bad.radius_xy = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(map.search(pts, bad).best.found);
}

}  // namespace
}  // namespace ispace_mapshare
