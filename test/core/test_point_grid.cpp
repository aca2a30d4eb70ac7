// PointGrid: the nearest point within the gate across cell borders (negative cells too), the
// first added of points equally near, nothing beyond the gate, and a query before build() refused.
#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

#include "ispace_mapshare/core/point_grid.h"

namespace ispace_mapshare {

TEST(PointGrid, NearestWithinTheGateAfterBuild) {
  const std::vector<Point2> pts = {{0.05, 0.05}, {-0.28, 0.0}, {0.31, 0.0}, {0.0, 0.0},
                                   {2.0, 2.0},   {0.31, 0.0}};
  PointGrid g(0.3);
  for (size_t k = 0; k < pts.size(); ++k) g.add(pts[k], static_cast<int>(k));
  EXPECT_THROW(g.nearest(pts, {0, 0}, 0.3), std::logic_error);
  g.build();
  EXPECT_EQ(g.nearest(pts, {0.01, 0.0}, 0.3), 3);    // across the cell border at 0
  EXPECT_EQ(g.nearest(pts, {-0.25, 0.0}, 0.3), 1);   // a negative cell
  EXPECT_EQ(g.nearest(pts, {0.29, 0.0}, 0.3), 2);    // of two at the same place, the first
  EXPECT_EQ(g.nearest(pts, {1.0, 1.0}, 0.3), -1);    // nothing within the gate
  EXPECT_EQ(g.nearest(pts, {2.0, 2.1}, 0.05), -1);   // the gate, not the cell
  EXPECT_EQ(g.nearest(pts, {2.0, 2.1}, 0.3), 4);
  PointGrid empty;
  EXPECT_EQ(empty.nearest(pts, {0, 0}, 0.3), -1);    // nothing added: nothing to build
}

}  // namespace ispace_mapshare
