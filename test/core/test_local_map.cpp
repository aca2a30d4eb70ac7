#include <gtest/gtest.h>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/core/local_map_builder.h"
#include "ispace_mapshare/io/map_io.h"
#include "fixtures/synthetic_scene.h"

using namespace ispace_mapshare;

namespace {
// Fraction of points sampled along the walls visible from the sensor whose cell is static.
double wallRecall(const LocalMap& m, const World2D& w, const Pose2& sensor) {
  int seen = 0, kept = 0;
  const Pose2 inv = sensor.inverse();
  for (const auto& s : w.segments()) {
    const double len = std::sqrt(dist2(s.a, s.b));
    for (double t = 0.05; t < len - 0.05; t += 0.05) {
      const Point2 p{s.a.x + (s.b.x - s.a.x) * t / len, s.a.y + (s.b.y - s.a.y) * t / len};
      // Visible: the ray from the sensor reaches it without hitting anything else first.
      const double d = std::sqrt(dist2(p, {sensor.x, sensor.y}));
      if (d > 4.5 || d < 0.3) continue;
      const double ang = std::atan2(p.y - sensor.y, p.x - sensor.x);
      if (std::fabs(wrapAngle(ang - sensor.yaw)) > deg2rad(115)) continue;
      const double r = w.raycast({sensor.x, sensor.y}, ang, 10.0);
      if (std::fabs(r - d) > 0.02) continue;
      // Grazing angles are hard for any grid; count walls seen within 70 deg of their normal.
      const double nx = -(s.b.y - s.a.y) / len, ny = (s.b.x - s.a.x) / len;
      if (std::fabs(nx * std::cos(ang) + ny * std::sin(ang)) < std::cos(deg2rad(70))) continue;
      ++seen;
      const Point2 q = inv.transform(p);
      // The wall lies on a cell border here and there: accept the cell or its 4-neighbours.
      bool st = false;
      for (const auto& o :
           {Point2{0, 0}, Point2{0.03, 0}, Point2{-0.03, 0}, Point2{0, 0.03}, Point2{0, -0.03}}) {
        const int idx = m.cellIndex({q.x + o.x, q.y + o.y});
        st = st || (idx >= 0 && m.isStatic(idx));
      }
      kept += st;
    }
  }
  return seen ? static_cast<double>(kept) / seen : 0.0;
}
}  // namespace

TEST(LocalMapBuilder, KeepsWallsAndDropsWalkingPerson) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 sensor{0.3, 0.3, deg2rad(45)};
  const Point2 a{1.0, 3.5}, b{3.5, 1.0};  // walks across the sensor's view
  const auto m = synthetic::buildLocalMap(w, sensor, 50, 7, true, a, b);
  EXPECT_GT(wallRecall(*m, w, sensor), 0.9);
  // No static cell anywhere along the person's path, away from the pillar.
  const Pose2 inv = sensor.inverse();
  int on_path = 0;
  for (int k = 0; k < 50; ++k) {
    const Circle c = synthetic::walkingPerson(a, b, k, 50);
    for (double ang = 0; ang < 2 * kPi; ang += 0.3) {
      const Point2 p = inv.transform({c.c.x + c.r * std::cos(ang), c.c.y + c.r * std::sin(ang)});
      const int idx = m->cellIndex(p);
      if (idx >= 0 && m->isStatic(idx) &&
          dist2(m->cellCenter(idx), inv.transform({2.0, 2.0})) > 0.5 * 0.5)
        ++on_path;
    }
  }
  EXPECT_EQ(on_path, 0);
}

TEST(LocalMapBuilder, WithoutClearingThePersonWouldStay) {
  // The same scene with free-space clearing disabled keeps the person's trail: this proves the
  // test above measures the clearing and not an empty map.
  const World2D w = synthetic::lShapedRoom();
  const Pose2 sensor{0.3, 0.3, deg2rad(45)};
  const Point2 a{1.0, 3.5}, b{3.5, 1.0};
  LocalMapBuilderParams p;
  p.clear_free_space = false;
  const auto m = synthetic::buildLocalMap(w, sensor, 50, 7, true, a, b, p);
  const Pose2 inv = sensor.inverse();
  int trail = 0;
  for (int k = 0; k < 50; k += 5) {
    const int idx = m->cellIndex(inv.transform(synthetic::walkingPerson(a, b, k, 50).c));
    for (int dj = -3; dj <= 3; ++dj)
      for (int di = -3; di <= 3; ++di) {
        const int j = idx + dj * m->width() + di;
        if (j >= 0 && j < m->width() * m->height() && m->isStatic(j)) {
          ++trail;
          dj = di = 4;
        }
      }
  }
  EXPECT_GE(trail, 5);
}

TEST(LocalMapBuilder, RaysKeptOrWalkedPerScanGiveTheSameMap) {
  // The rays' cells kept for the scan layout (the default) or walked per scan (a layout beyond
  // max_ray_cells): the same counts, byte for byte; a layout change (another field of view)
  // rebuilds the kept ones.
  LocalMapBuilderParams walked;
  walked.max_ray_cells = 0;
  LocalMapBuilder a, b(walked);
  const World2D w = synthetic::lShapedRoom();
  std::mt19937_64 rng(3);
  LaserSpec wide = synthetic::fixedSensorSpec(), narrow = wide;
  narrow.fov *= 0.5;
  narrow.beams /= 2;
  for (int k = 0; k < 12; ++k) {
    const LaserScan2D s = simulateScan(w, {6.0, 2.2, 2.0}, k % 3 ? wide : narrow, &rng, 0.1 * k);
    ASSERT_EQ(a.insertScan(s), ScanError::kOk);
    ASSERT_EQ(b.insertScan(s), ScanError::kOk);
  }
  EXPECT_EQ(a.serialize(), b.serialize());
  EXPECT_GT(a.build()->staticCells().size(), 20u);
}

TEST(LocalMapBuilder, BeamDirectionsFollowTheScansLayout) {
  // The beams' directions are kept for the scans' layout: after a scan of another layout, a scan
  // gives the same counts as in a builder that never saw the first layout (a copy through
  // serialize keeps the counts, not the directions), and the hits are where the beams ended.
  const World2D w = synthetic::lShapedRoom();
  std::mt19937_64 rng(5);
  LaserSpec wide = synthetic::fixedSensorSpec(), narrow = wide;
  narrow.fov *= 0.5;  // as many beams, other angles
  const Pose2 at{6.0, 2.2, 2.0};
  const LaserScan2D first = simulateScan(w, at, wide, &rng);
  const LaserScan2D second = simulateScan(w, at, narrow, &rng);
  LocalMapBuilder a, b;
  ASSERT_EQ(a.insertScan(first), ScanError::kOk);
  b.deserialize(a.serialize(), "test");
  ASSERT_EQ(a.insertScan(second), ScanError::kOk);
  ASSERT_EQ(b.insertScan(second), ScanError::kOk);
  EXPECT_EQ(a.serialize(), b.serialize());
  LocalMapBuilder c;
  ASSERT_EQ(c.insertScan(second), ScanError::kOk);
  const auto map = c.build();
  const int on_wall = static_cast<int>(second.ranges.size() / 3);
  const double r = second.ranges[on_wall];
  ASSERT_TRUE(std::isfinite(r));
  const double ang = second.angle_min + on_wall * second.angle_increment;
  const int cell = map->cellIndex({r * std::cos(ang), r * std::sin(ang)});
  ASSERT_GE(cell, 0);
  EXPECT_GT(map->hitsData()[static_cast<size_t>(cell)], 0u);
}

TEST(LocalMapBuilder, RejectsBadScanWithReason) {
  LocalMapBuilder b;
  LaserScan2D s;
  EXPECT_EQ(b.insertScan(s), ScanError::kEmpty);
  EXPECT_EQ(b.scanCount(), 0u);
}

TEST(LocalMapBuilder, CentroidsAreSubCell) {
  // A wall at x = 2.03 in front of the sensor: static centroids must sit on it, not on the
  // cell centre 2.05.
  World2D w;
  w.addSegment({2.03, -3}, {2.03, 3});
  LocalMapBuilder b;
  std::mt19937_64 rng(3);
  LaserSpec spec = synthetic::fixedSensorSpec();
  for (int k = 0; k < 20; ++k) b.insertScan(simulateScan(w, {}, spec, &rng));
  const auto m = b.build();
  int n = 0;
  double sum = 0;
  for (const auto& c : m->staticCells())
    if (std::fabs(c.centroid.y) < 1.0) {
      sum += c.centroid.x;
      ++n;
    }
  ASSERT_GT(n, 5);
  EXPECT_NEAR(sum / n, 2.03, 0.005);
  // Normals of a straight wall point along x.
  for (const auto& c : m->staticCells())
    if (std::fabs(c.centroid.y) < 1.0 && (c.normal.x != 0 || c.normal.y != 0)) {
      EXPECT_GT(std::fabs(c.normal.x), 0.98);
    }
}

TEST(LocalMap, RepresentativePointsTieBreakFarthestAndClosest) {
  LocalMap::Geometry g;
  g.resolution = 1.0;
  g.width = g.height = 10;
  g.origin_x = g.origin_y = -5.0;
  std::vector<float> lo(100, -2.0f);
  auto at = [&](int i, int j) -> float& { return lo[j * 10 + i]; };
  at(6, 5) = 3.5f;  // centre (1.5, 0.5): close (no hits given: centroids are cell centres)
  at(9, 9) = 3.5f;  // (4.5, 4.5): far
  at(7, 7) = 3.5f;  // in between, tied
  at(5, 5) = 2.0f;  // static but lower: never a representative
  const auto m = LocalMap::build(g, lo, {}, {}, {});
  const auto& r = m->representativePoints();
  ASSERT_TRUE(r.valid);
  EXPECT_DOUBLE_EQ(r.p1.x, 4.5);
  EXPECT_DOUBLE_EQ(r.p1.y, 4.5);
  EXPECT_DOUBLE_EQ(r.p2.x, 1.5);
  EXPECT_DOUBLE_EQ(r.p2.y, 0.5);
  EXPECT_EQ(m->staticCells().size(), 4u);
}

TEST(LocalMap, SingleTopCellTakesTheNextBest) {
  LocalMap::Geometry g;
  g.resolution = 1.0;
  g.width = g.height = 4;
  std::vector<float> lo(16, -2.0f);
  lo[5] = 3.5f;
  lo[10] = 2.0f;
  lo[15] = 1.5f;
  const auto m = LocalMap::build(g, lo, {}, {}, {});
  ASSERT_TRUE(m->representativePoints().valid);
  EXPECT_EQ(m->representativePoints().cell1, 5);
  EXPECT_EQ(m->representativePoints().cell2, 10);
}

TEST(LocalMap, OneStaticCellHasNoRepresentativePoints) {
  LocalMap::Geometry g;
  g.width = g.height = 4;
  std::vector<float> lo(16, -2.0f);
  lo[3] = 3.0f;
  const auto m = LocalMap::build(g, lo, {}, {}, {});
  EXPECT_FALSE(m->representativePoints().valid);
}

TEST(LocalMap, BuildRejectsWrongSizes) {
  LocalMap::Geometry g;
  g.width = g.height = 4;
  EXPECT_THROW(LocalMap::build(g, std::vector<float>(15), {}, {}, {}), std::invalid_argument);
  EXPECT_THROW(LocalMap::build(g, std::vector<float>(16), std::vector<uint16_t>(3), {}, {}),
               std::invalid_argument);
  g.resolution = 0.0;
  EXPECT_THROW(LocalMap::build(g, std::vector<float>(16), {}, {}, {}), std::invalid_argument);
}

TEST(LocalMapBuilder, SaveAndLoadKeepTheMap) {
  const World2D w = synthetic::lShapedRoom();
  LocalMapBuilder a;
  std::mt19937_64 rng(4);
  for (int k = 0; k < 10; ++k)
    a.insertScan(simulateScan(w, {0.3, 0.3, 0.7}, synthetic::fixedSensorSpec(), &rng));
  const std::string path = "/tmp/ispace_mapshare_test_local_map.bin";
  saveLocalMapCounts(a, path);
  LocalMapBuilder b;
  loadLocalMapCounts(b, path);
  EXPECT_EQ(b.scanCount(), 10u);
  const auto ma = a.build(), mb = b.build();
  EXPECT_EQ(ma->staticCells().size(), mb->staticCells().size());
  EXPECT_EQ(ma->logOddsData(), mb->logOddsData());
  // Another grid, a truncated file, not a map: named errors, the builder is unchanged.
  LocalMapBuilderParams other;
  other.resolution = 0.05;
  LocalMapBuilder c(other);
  EXPECT_THROW(loadLocalMapCounts(c, path), std::runtime_error);
  writeFileAtomic(path, readFile(path).substr(0, 100));
  EXPECT_THROW(loadLocalMapCounts(b, path), std::runtime_error);
  EXPECT_EQ(b.scanCount(), 10u);
  writeFileAtomic(path, "hello");
  EXPECT_THROW(loadLocalMapCounts(b, path), std::runtime_error);
  EXPECT_THROW(loadLocalMapCounts(b, "/nonexistent/map.bin"), std::runtime_error);
}
