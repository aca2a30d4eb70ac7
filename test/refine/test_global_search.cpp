// The global search: a known pose on a hand-built map, ambiguous on a symmetric one.
#include <gtest/gtest.h>

#include <limits>
#include <stdexcept>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/global_search.h"
#include "ispace_mapshare/refine/sharing_refinement.h"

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
  // The second mode is the best pose outside the first's neighbourhood (it is searched from the
  // nodes the first search left): a search of the second's surroundings alone, all yaws, the
  // first mode outside it, finds the same score there.
  SearchWindow around{r.second.pose, 0.5, kPi};
  const GlobalSearchResult o = GlobalSearchMap(map).search(staticPoints(w, truth), around);
  ASSERT_TRUE(o.best.found);
  EXPECT_EQ(o.best.score, r.second.score);
  EXPECT_LT(poseError(o.best.pose, r.second.pose).xy, 0.1);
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
  // A floor above the second mode (the floor is the best's; the second is still the best pose
  // outside its neighbourhood, from branches the floor had cut).
  ASSERT_LT(r.second.score, r.best.score);
  floor_near.min_score = 0.5 * (r.second.score + r.best.score);
  const GlobalSearchResult above = map.search(pts, floor_near);
  ASSERT_TRUE(above.second.found);
  EXPECT_EQ(above.second.score, r.second.score);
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

TEST(GlobalSearch, AMarginAndARebuildGiveTheSameResults) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 truth{6.0, 2.2, 2.0};
  const std::vector<Point2> pts = staticPoints(w, truth);
  const GridMap grid = synthetic::rasterise(w, 0.05);
  const SearchWindow win{{truth.x + 0.3, truth.y - 0.2, truth.yaw + deg2rad(4.0)}, 1.5,
                         deg2rad(8.0)};
  const GlobalSearchMap plain(grid);
  GlobalSearchMap wide(GridMap{}, {}, 0);  // built for nothing first, then rebuilt
  EXPECT_TRUE(wide.empty());
  EXPECT_FALSE(wide.search(pts, win).best.found);
  wide.rebuild(grid, 200);  // wider than any point falls off the map
  ASSERT_FALSE(wide.empty());
  for (const SearchWindow* sw : {&win, static_cast<const SearchWindow*>(nullptr)}) {
    const GlobalSearchResult a = sw ? plain.search(pts, *sw) : plain.search(pts);
    const GlobalSearchResult b = sw ? wide.search(pts, *sw) : wide.search(pts);
    ASSERT_TRUE(a.best.found && b.best.found && a.second.found && b.second.found);
    for (const auto& [x, y] :
         {std::make_pair(a.best, b.best), std::make_pair(a.second, b.second)}) {
      EXPECT_EQ(x.pose.x, y.pose.x);
      EXPECT_EQ(x.pose.y, y.pose.y);
      EXPECT_EQ(x.pose.yaw, y.pose.yaw);
      EXPECT_EQ(x.score, y.score);
    }
    // The margin's bounds are as tight or tighter (the blocks off the map's corner see only
    // their own cells).
    EXPECT_LE(b.evaluated, a.evaluated);
  }
  EXPECT_EQ(wide.score(pts, truth), plain.score(pts, truth));
  // A map that cannot be searched: a named error, not a crash.
  GridMap bad = grid;
  bad.resolution = 0.0;
  EXPECT_THROW(wide.rebuild(bad), std::invalid_argument);
  bad = grid;
  bad.occupancy.pop_back();
  EXPECT_THROW(GlobalSearchMap{bad}, std::invalid_argument);
  // Rebuilt on another map: as one built for it.
  const GridMap coarse = synthetic::rasterise(w, 0.1);
  wide.rebuild(coarse, 3);
  const GlobalSearchResult c = wide.search(pts, win), d = GlobalSearchMap(coarse).search(pts, win);
  EXPECT_EQ(c.best.pose.x, d.best.pose.x);
  EXPECT_EQ(c.best.pose.yaw, d.best.pose.yaw);
  EXPECT_EQ(c.best.score, d.best.score);
}

TEST(GlobalSearch, PosesThatScoreAlikeGiveTheFirstInYawRowColumnOrder) {
  // One occupied cell and one point: at every yaw some translation puts the point on that cell
  // (score 1). The first yaw (0, the full search's) wins, at its one translation.
  GridMap g;
  g.resolution = 0.1;
  g.width = g.height = 40;
  g.occupancy.assign(1600, 0.0f);
  g.occupancy[20 * 40 + 20] = 1.0f;
  const GlobalSearchResult r = GlobalSearchMap(g).search({{1.05, 0.05}});
  ASSERT_TRUE(r.best.found);
  EXPECT_EQ(r.best.score, 1.0);
  EXPECT_EQ(r.best.pose.yaw, 0.0);
  EXPECT_NEAR(r.best.pose.x, 1.0, 1e-9);
  EXPECT_NEAR(r.best.pose.y, 2.0, 1e-9);
  // The second mode likewise: the first yaw outside the best's 20 deg that reaches the cell.
  ASSERT_TRUE(r.second.found);
  EXPECT_EQ(r.second.score, 1.0);
  EXPECT_GE(std::abs(r.second.pose.yaw), deg2rad(20.0) - 1e-9);
}

TEST(GlobalSearch, TheSecondModeBelowTheFloorIsStillTheBestOutsideTheFirst) {
  // One pattern twice, 3 m apart at the same yaw, the second copy missing a third of its cells:
  // within one window the best is the full copy and the second mode the partial one, whose
  // branches a floor between the two cut during the first search.
  std::vector<Point2> pattern;
  for (int k = 0; k < 60; ++k) {
    const double a = 2.0 * kPi * k / 60.0, r = 0.6 + 0.3 * std::sin(3.0 * a) + 0.1 * (k % 4);
    pattern.push_back({r * std::cos(a), r * std::sin(a)});
  }
  GridMap g;
  g.resolution = 0.05;
  g.width = 200, g.height = 100;
  g.occupancy.assign(static_cast<size_t>(g.width) * g.height, 0.0f);
  const auto mark = [&g](double x, double y) {
    g.occupancy[static_cast<size_t>(std::floor(y / g.resolution)) * g.width +
                static_cast<size_t>(std::floor(x / g.resolution))] = 1.0f;
  };
  for (size_t k = 0; k < pattern.size(); ++k) {
    mark(2.5 + pattern[k].x, 2.5 + pattern[k].y);
    if (k % 3 != 0) mark(5.5 + pattern[k].x, 2.5 + pattern[k].y);
  }
  const GlobalSearchMap map(g);
  SearchWindow w{{4.0, 2.5, 0.0}, 2.5, deg2rad(3.0)};
  const GlobalSearchResult r = map.search(pattern, w);
  ASSERT_TRUE(r.best.found);
  ASSERT_TRUE(r.second.found);
  EXPECT_LT(poseError(r.best.pose, {2.5, 2.5, 0.0}).xy, 0.1);
  EXPECT_LT(poseError(r.second.pose, {5.5, 2.5, 0.0}).xy, 0.1);
  ASSERT_LT(r.second.score, r.best.score);
  // The same second mode with a floor between the two modes, and alone in a window of its own.
  SearchWindow floor = w;
  floor.min_score = 0.5 * (r.second.score + r.best.score);
  const GlobalSearchResult f = map.search(pattern, floor);
  ASSERT_TRUE(f.second.found);
  EXPECT_EQ(f.second.score, r.second.score);
  const GlobalSearchResult alone = map.search(pattern, {{5.5, 2.5, 0.0}, 0.6, deg2rad(3.0)});
  EXPECT_EQ(alone.best.score, r.second.score);
}

TEST(Relocation, TheBestScoringModeThatFitsIsKeptWhateverItsCorrespondences) {
  // freiburg-101's sensor 5 (fixed sensors, no guess): the true mode scored 0.855 with 1625
  // residuals, a mode 13 m off 0.785 with 2042; both consistent.
  Relocation::Mode best{{7.81, -4.69, 2.45}, 0.855, true, true, 1625, 0};
  Relocation::Mode second{{-3.21, 2.24, -2.22}, 0.785, true, true, 2042, 0};
  EXPECT_EQ(keptMode({best, second}), 0);
  // One that does not fit (conflicts: the robot's points in its free space), or was not refined
  // (nothing corresponds), is passed over.
  Relocation::Mode conflicting = best;
  conflicting.consistent = false;
  EXPECT_EQ(keptMode({conflicting, second}), 1);
  Relocation::Mode unrefined = best;
  unrefined.refined = false;
  EXPECT_EQ(keptMode({unrefined, second}), 1);
  EXPECT_EQ(keptMode({conflicting, unrefined}), -1);
  EXPECT_EQ(keptMode({}), -1);
}

}  // namespace
}  // namespace ispace_mapshare
