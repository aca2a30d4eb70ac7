#include <gtest/gtest.h>

#include "ispace_mapshare/core/cell_correspondence.h"

using namespace ispace_mapshare;

namespace {
// 10 x 10 cells of 0.5 m from (0, 0); static cells: (2,3), (3,3), (7,7). Row 9 unobserved.
LocalMap::ConstPtr handGrid() {
  LocalMap::Geometry g;
  g.resolution = 0.5;
  g.width = g.height = 10;
  std::vector<float> lo(100, -3.0f);
  std::vector<uint8_t> obs(100, 1);
  lo[3 * 10 + 2] = lo[3 * 10 + 3] = lo[7 * 10 + 7] = 3.0f;
  for (int i = 0; i < 10; ++i) obs[90 + i] = 0;
  return LocalMap::build(g, lo, {}, {}, obs);
}
}  // namespace

TEST(CellCorrespondence, CountsExactly) {
  const auto m = handGrid();
  const std::vector<Point2> pts = {
      {1.2, 1.7},   // cell (2,3): match
      {1.3, 1.6},   // same cell again: match (points are counted)
      {1.6, 1.6},   // (3,3): match
      {3.8, 3.8},   // (7,7): match
      {0.2, 0.2},   // free
      {2.6, 1.6},   // (5,3) free, next to nothing static
      {2.0, 4.7},   // row 9: unobserved, not counted at all
      {-1.0, 0.0},  // outside
  };
  CorrespondenceParams p;
  p.collect_cells = true;
  const auto r = countCorrespondences(*m, pts, p);
  EXPECT_EQ(r.matched_points, 4);
  EXPECT_EQ(r.points_in_map, 6);
  EXPECT_DOUBLE_EQ(r.ratio, 4.0 / 6.0);
  EXPECT_EQ(r.matched_cells, (std::vector<int>{32, 33, 77}));
}

TEST(CellCorrespondence, RadiusAndRange) {
  const auto m = handGrid();
  CorrespondenceParams p;
  p.match_radius_cells = 1;
  // (4,3) is next to (3,3); (5,3) is two away.
  auto r = countCorrespondences(*m, {{2.2, 1.6}, {2.6, 1.6}}, p);
  EXPECT_EQ(r.matched_points, 1);
  EXPECT_EQ(r.points_in_map, 2);
  p.match_radius_cells = 0;
  p.max_range = 2.5;  // (3.8, 3.8) is 5.4 m away, (1.2, 1.7) 2.1 m
  r = countCorrespondences(*m, {{3.8, 3.8}, {1.2, 1.7}}, p);
  EXPECT_EQ(r.matched_points, 1);
  EXPECT_EQ(r.points_in_map, 1);
}

TEST(CellCorrespondence, EmptyScanGivesZeroRatio) {
  const auto r = countCorrespondences(*handGrid(), {});
  EXPECT_EQ(r.points_in_map, 0);
  EXPECT_EQ(r.ratio, 0.0);
}
