#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/core/normal_equations.h"
#include "ispace_mapshare/core/scan_alignment.h"

using namespace ispace_mapshare;

namespace {
struct AlignScene {
  World2D world = synthetic::lShapedRoom();
  Pose2 sensor{0.4, 0.3, 0.6};
  LocalMap::ConstPtr map = synthetic::buildLocalMap(world, sensor, 40, 7, false);
  std::vector<Point2> scan() const {
    std::mt19937_64 rng(11);
    std::vector<Point2> all, one;
    for (const Pose2& r : {Pose2{2.0, 2.0, 0.2}, Pose2{3.0, 1.5, 1.4}}) {
      one = synthetic::robotScanWorld(world, r, rng);
      all.insert(all.end(), one.begin(), one.end());
    }
    return all;
  }
};
}  // namespace

TEST(ScanAlignment, RecoversAnOffsetSensorPose) {
  const AlignScene s;
  const auto pts = s.scan();
  const Pose2 start{s.sensor.x + 0.15, s.sensor.y - 0.10, s.sensor.yaw + deg2rad(2.0)};
  const AlignmentResult a = alignToLocalMap(*s.map, pts, start);
  ASSERT_TRUE(a.updated);
  const PoseError e = poseError(a.pose, s.sensor);
  EXPECT_LT(e.xy, 0.03);
  EXPECT_LT(rad2deg(e.yaw), 0.5);
  EXPECT_GT(a.inliers, 100);
  EXPECT_LT(a.rms, 0.05);
}

TEST(ScanAlignment, StaysPutAtTheTruthAndRefusesTooFewPoints) {
  const AlignScene s;
  const auto pts = s.scan();
  const AlignmentResult at = alignToLocalMap(*s.map, pts, s.sensor);
  EXPECT_LT(poseError(at.pose, s.sensor).xy, 0.02);
  const std::vector<Point2> few(pts.begin(), pts.begin() + 5);
  const AlignmentResult none = alignToLocalMap(*s.map, few, s.sensor);
  EXPECT_FALSE(none.updated);
  // A scan far from any structure has no correspondences: no update, pose unchanged.
  const AlignmentResult away = alignToLocalMap(*s.map, pts, {s.sensor.x + 30, s.sensor.y, 0});
  EXPECT_FALSE(away.updated);
}

TEST(ScanAlignment, ManyPointsAreThinnedEvenlyToTheCap) {
  const AlignScene s;
  const auto pts = s.scan();
  const Pose2 start{s.sensor.x + 0.15, s.sensor.y - 0.10, s.sensor.yaw + deg2rad(2.0)};
  AlignmentParams p;
  p.max_points = pts.size() / 3;  // every 3rd point (or 4th, when the size is not a multiple)
  const size_t k = (pts.size() + p.max_points - 1) / p.max_points;
  std::vector<Point2> every_kth;
  for (size_t i = 0; i < pts.size(); i += k) every_kth.push_back(pts[i]);
  ASSERT_LE(every_kth.size(), p.max_points);
  // Exactly the alignment of those points, and still the sensor's pose.
  const AlignmentResult capped = alignToLocalMap(*s.map, pts, start, p);
  const AlignmentResult by_hand = alignToLocalMap(*s.map, every_kth, start);
  EXPECT_EQ(capped.inliers, by_hand.inliers);
  EXPECT_EQ(capped.pose.x, by_hand.pose.x);
  EXPECT_EQ(capped.pose.yaw, by_hand.pose.yaw);
  EXPECT_LT(poseError(capped.pose, s.sensor).xy, 0.03);
  const AlignmentResult all = alignToLocalMap(*s.map, pts, start);
  EXPECT_GT(all.inliers, 2 * capped.inliers);
  // At or under the cap nothing is dropped.
  p.max_points = pts.size();
  EXPECT_EQ(alignToLocalMap(*s.map, pts, start, p).inliers, all.inliers);
}

TEST(AxisCell, IsTheFloorsCellInsideAndMinusOneOutside) {
  // origin -1, 0.05 m cells, 40 of them: [-1, 1).
  const double res = 0.05;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  for (int k = 0; k < 20000; ++k) {
    const double v = u(rng);
    const int f = static_cast<int>(std::floor((v + 1.0) / res));
    EXPECT_EQ(axisCell(v, -1.0, res, 40), f >= 0 && f < 40 ? f : -1) << v;
  }
  EXPECT_EQ(axisCell(-1.0, -1.0, res, 40), 0);
  EXPECT_EQ(axisCell(-1.0 - 1e-12, -1.0, res, 40), -1);  // truncation alone would give 0
  EXPECT_EQ(axisCell(1.0, -1.0, res, 40), -1);
  EXPECT_EQ(axisCell(std::nan(""), -1.0, res, 40), -1);
  EXPECT_EQ(axisCell(1e300, -1.0, res, 40), -1);
  EXPECT_EQ(axisCell(-std::numeric_limits<double>::infinity(), -1.0, res, 40), -1);
}

TEST(NormalEquations3, SumsBitForBitAsEigen) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero(), H2 = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero(), g2 = Eigen::Vector3d::Zero();
  NormalEquations3 a, b;
  for (int k = 0; k < 1000; ++k) {
    const Eigen::Vector3d j(n(rng), n(rng), n(rng));
    const double w = std::exp(n(rng)), r = n(rng);
    H += w * j * j.transpose();
    g += w * j * r;
    a.add(w, j.x(), j.y(), j.z(), r);
    H2 += w * j * j.transpose();
    g2 += w * r * j;
    b.addWeightedResidual(w, j, r);
  }
  for (int r = 0; r < 3; ++r) {
    EXPECT_EQ(a.g()(r), g(r));
    EXPECT_EQ(b.g()(r), g2(r));
    for (int c = 0; c <= r; ++c) {  // the lower triangle, which LDLT reads
      EXPECT_EQ(a.H()(r, c), H(r, c));
      EXPECT_EQ(b.H()(r, c), H2(r, c));
      EXPECT_EQ(a.H()(c, r), a.H()(r, c));
    }
  }
  EXPECT_EQ(a.H().ldlt().solve(a.g()), H.ldlt().solve(g));
}
