// PointGrid: the nearest point within the gate across cell borders (negative cells too), the
// first added of points equally near (in one cell or in two), nothing beyond the gate, and a
// query before build() refused; against a brute-force search on points around the origin (the
// query's own cell first, then only the neighbours that could hold a nearer point).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "ispace_mapshare/core/point_grid.h"

namespace ispace_mapshare {

TEST(PointGrid, NearestWithinTheGateAfterBuild) {
  const std::vector<Point2> pts = {{0.05, 0.05}, {-0.28, 0.0}, {0.31, 0.0}, {0.0, 0.0},
                                   {2.0, 2.0},   {0.31, 0.0}};
  PointGrid g(0.3);
  for (size_t k = 0; k < pts.size(); ++k) g.add(pts[k], static_cast<int>(k));
  EXPECT_THROW(g.nearest({0, 0}, 0.3), std::logic_error);
  g.build();
  EXPECT_EQ(g.nearest({0.01, 0.0}, 0.3), 3);    // across the cell border at 0
  EXPECT_EQ(g.nearest({-0.25, 0.0}, 0.3), 1);   // a negative cell
  EXPECT_EQ(g.nearest({0.29, 0.0}, 0.3), 2);    // of two at the same place, the first
  EXPECT_EQ(g.nearest({1.0, 1.0}, 0.3), -1);    // nothing within the gate
  EXPECT_EQ(g.nearest({2.0, 2.1}, 0.05), -1);   // the gate, not the cell
  EXPECT_EQ(g.nearest({2.0, 2.1}, 0.3), 4);
  // No gate, a negative or a NaN one: nothing is nearer (the point itself neither).
  EXPECT_EQ(g.nearest({2.0, 2.0}, 0.0), -1);
  EXPECT_EQ(g.nearest({2.0, 2.0}, -0.1), -1);
  EXPECT_EQ(g.nearest({2.0, 2.0}, std::nan("")), -1);
  EXPECT_EQ(g.nearest({2.0, 2.0}, 1e-6), 4);
  PointGrid empty;
  EXPECT_EQ(empty.nearest({0, 0}, 0.3), -1);    // nothing added: nothing to build
}

TEST(PointGrid, OfTwoEquallyNearInTwoCellsTheFirstAdded) {
  // The query's own cell is searched first; the tie still goes to the point added first.
  for (const bool own_first : {true, false}) {
    PointGrid g(0.25);
    const Point2 own{0.375, 0.1}, other{0.125, 0.1};  // 0.125 either side of (0.25, 0.1)
    g.add(own_first ? own : other, 0);
    g.add(own_first ? other : own, 1);
    g.build();
    EXPECT_EQ(g.nearest({0.25, 0.1}, 0.2), 0) << (own_first ? "own cell's first" : "other's");
  }
}

TEST(PointGrid, SameAsABruteForceSearchAcrossTheAxes) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Point2> pts;
  for (int k = 0; k < 400; ++k) pts.push_back({u(rng), u(rng)});
  for (int k = 0; k < 40; ++k) pts.push_back(pts[static_cast<size_t>(k) * 7]);  // exact ties
  PointGrid g(0.15);
  for (size_t k = 0; k < pts.size(); ++k) g.add(pts[k], static_cast<int>(k));
  g.build();
  // Gates within one cell, of several rings (0.5: 4 cells) and of more than 16 cells (every
  // point searched).
  const double gates[] = {0.05, 0.15, 0.3, 0.5, 3.0};
  int found = 0;
  for (int n = 0; n < 5000; ++n) {
    const Point2 q = n % 3 ? Point2{u(rng), u(rng)} : pts[static_cast<size_t>(n) % pts.size()];
    const double gate = gates[n % 5];
    int best = -1;
    double bd = gate * gate;
    for (size_t k = 0; k < pts.size(); ++k)
      if (dist2(pts[k], q) < bd) bd = dist2(pts[k], q), best = static_cast<int>(k);
    ASSERT_EQ(g.nearest(q, gate), best) << "query " << q.x << ", " << q.y << " gate " << gate;
    found += best >= 0;
  }
  EXPECT_GT(found, 3000);  // the queries do find points (not only -1 == -1)
}

TEST(PointGrid, NonFiniteQueriesAndPointsAndABadCell) {
  PointGrid g(0.1);
  g.add({std::nan(""), 0.0}, 0);
  g.add({0.0, INFINITY}, 1);
  g.add({0.02, 0.0}, 2);
  g.build();
  EXPECT_EQ(g.nearest({0.0, 0.0}, 0.5), 2);  // the finite one; the others are never found
  EXPECT_EQ(g.nearest({std::nan(""), 0.0}, 0.5), -1);
  EXPECT_EQ(g.nearest({0.0, -INFINITY}, 1e3), -1);
  EXPECT_EQ(g.nearest({0.0, 0.0}, INFINITY), 2);  // every point searched
  EXPECT_THROW(PointGrid(0.0), std::invalid_argument);
  EXPECT_THROW(PointGrid(std::nan("")), std::invalid_argument);
}

}  // namespace ispace_mapshare
