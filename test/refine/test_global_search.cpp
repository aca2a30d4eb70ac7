// The global search: a known pose on a hand-built map, ambiguous on a symmetric one.
#include <gtest/gtest.h>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/global_search.h"

namespace ispace_mapshare {
namespace {

/** The world's segments and circles rasterised as a map_server-like grid (0.9 on structure). */
GridMap rasterise(const World2D& w, double res) {
  double x0, y0, x1, y1;
  w.bounds(x0, y0, x1, y1);
  GridMap g;
  g.resolution = res;
  g.origin_x = x0 - 1.0;
  g.origin_y = y0 - 1.0;
  g.width = static_cast<int>((x1 - x0 + 2.0) / res);
  g.height = static_cast<int>((y1 - y0 + 2.0) / res);
  g.occupancy.assign(static_cast<size_t>(g.width) * g.height, 0.1f);
  auto mark = [&](const Point2& p) {
    const int i = static_cast<int>(std::floor((p.x - g.origin_x) / res));
    const int j = static_cast<int>(std::floor((p.y - g.origin_y) / res));
    if (i >= 0 && j >= 0 && i < g.width && j < g.height)
      g.occupancy[static_cast<size_t>(j) * g.width + i] = 0.9f;
  };
  for (const Segment& s : w.segments()) {
    const double len = std::hypot(s.b.x - s.a.x, s.b.y - s.a.y);
    for (double t = 0; t <= len; t += 0.25 * res)
      mark({s.a.x + (s.b.x - s.a.x) * t / len, s.a.y + (s.b.y - s.a.y) * t / len});
  }
  for (const Circle& c : w.circles())
    for (double a = 0; a < 2 * kPi; a += 0.02)
      mark({c.c.x + c.r * std::cos(a), c.c.y + c.r * std::sin(a)});
  return g;
}

std::vector<Point2> staticPoints(const World2D& w, const Pose2& sensor) {
  const LocalMap::ConstPtr m = synthetic::buildLocalMap(w, sensor, 20, 7, false);
  std::vector<Point2> pts;
  for (const StaticCell& c : m->staticCells()) pts.push_back(c.centroid);
  return pts;
}

TEST(GlobalSearch, FindsASensorWithoutAGuess) {
  const World2D w = synthetic::lShapedRoom();
  const GridMap map = rasterise(w, 0.05);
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

TEST(GlobalSearch, ASymmetricRoomIsAmbiguous) {
  World2D w;  // a plain 6 x 4 m rectangle: a sensor in it fits as well turned by 180 deg
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  const GridMap map = rasterise(w, 0.05);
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
}

}  // namespace
}  // namespace ispace_mapshare
