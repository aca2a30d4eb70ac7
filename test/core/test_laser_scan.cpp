#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "ispace_mapshare/core/laser_scan.h"

using namespace ispace_mapshare;

namespace {
LaserScan2D goodScan(int n = 11) {
  LaserScan2D s;
  s.angle_min = -0.5;
  s.angle_increment = 0.1;
  s.angle_max = s.angle_min + (n - 1) * s.angle_increment;
  s.range_min = 0.1;
  s.range_max = 10.0;
  s.ranges.assign(n, 2.0f);
  return s;
}
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
}  // namespace

TEST(ScanValidation, GoodScanIsOk) { EXPECT_EQ(validateScan(goodScan()), ScanError::kOk); }

TEST(ScanValidation, EachBadCaseHasItsReason) {
  LaserScan2D s = goodScan();
  s.ranges.clear();
  EXPECT_EQ(validateScan(s), ScanError::kEmpty);

  s = goodScan();
  s.angle_increment = std::nan("");
  EXPECT_EQ(validateScan(s), ScanError::kNonFiniteHeader);
  s = goodScan();
  s.range_max = std::numeric_limits<double>::infinity();
  EXPECT_EQ(validateScan(s), ScanError::kNonFiniteHeader);

  s = goodScan();
  s.angle_increment = 0.0;
  EXPECT_EQ(validateScan(s), ScanError::kZeroIncrement);

  s = goodScan();
  s.angle_increment = -0.1;
  EXPECT_EQ(validateScan(s), ScanError::kInconsistentIncrement);

  s = goodScan();
  s.ranges.resize(20, 1.0f);
  EXPECT_EQ(validateScan(s), ScanError::kSizeMismatch);

  s = goodScan();
  s.range_min = -0.1;
  EXPECT_EQ(validateScan(s), ScanError::kNegativeRangeLimits);

  s = goodScan();
  s.range_min = 20.0;
  EXPECT_EQ(validateScan(s), ScanError::kInvertedRangeLimits);

  s = goodScan();
  s.ranges.assign(s.ranges.size(), kNaN);
  EXPECT_EQ(validateScan(s), ScanError::kAllNaN);

  // Regression: a 1-beam scan (angle_min == angle_max) passed and aborted MRPT (nRays >= 2).
  s = goodScan(1);
  EXPECT_EQ(s.angle_min, s.angle_max);
  EXPECT_EQ(validateScan(s), ScanError::kTooFewBeams);
  s = goodScan(2);
  s.angle_max = s.angle_min;
  EXPECT_EQ(validateScan(s), ScanError::kTooFewBeams);
  EXPECT_EQ(validateScan(goodScan(2)), ScanError::kOk);

  // Every reason has its own text.
  EXPECT_STRNE(toString(ScanError::kSizeMismatch), toString(ScanError::kEmpty));
  EXPECT_NE(std::string(toString(ScanError::kNegativeRangeLimits)).find("negative"),
            std::string::npos);
}

TEST(ScanValidation, DecreasingAnglesAreValid) {
  LaserScan2D s = goodScan();
  std::swap(s.angle_min, s.angle_max);
  s.angle_increment = -0.1;
  EXPECT_EQ(validateScan(s), ScanError::kOk);
}

TEST(ScanValidation, OffByOneBeamCountIsAccepted) {
  LaserScan2D s = goodScan();
  s.ranges.push_back(2.0f);  // drivers that count angle_max as one past the last beam
  EXPECT_EQ(validateScan(s), ScanError::kOk);
}

TEST(ScanToPoints, SkipsNaNInfAndOutOfLimits) {
  LaserScan2D s = goodScan();
  s.ranges[0] = kNaN;
  s.ranges[1] = kInf;   // REP 117: no return
  s.ranges[2] = -kInf;  // too close
  s.ranges[3] = 0.05f;  // below range_min
  s.ranges[4] = 11.0f;  // above range_max
  s.ranges[5] = 1.0f;   // angle 0: straight ahead
  const auto pts = scanToPoints(s);
  EXPECT_EQ(pts.size(), 6u);  // beams 5..10
  EXPECT_NEAR(pts[0].x, 1.0, 1e-9);
  EXPECT_NEAR(pts[0].y, 0.0, 1e-9);
  // max_range and a pose.
  const auto far = scanToPoints(s, Pose2{1.0, 2.0, kPi / 2}, 1.5);
  ASSERT_EQ(far.size(), 1u);
  EXPECT_NEAR(far[0].x, 1.0, 1e-9);
  EXPECT_NEAR(far[0].y, 3.0, 1e-9);
}

TEST(Geometry, ComposeInverseRoundTrip) {
  const Pose2 a{1.0, -2.0, 0.7}, b{0.3, 0.4, -2.9};
  const Pose2 c = a.compose(b);
  const Pose2 back = a.inverse().compose(c);
  EXPECT_NEAR(back.x, b.x, 1e-12);
  EXPECT_NEAR(back.y, b.y, 1e-12);
  EXPECT_NEAR(back.yaw, b.yaw, 1e-12);
  EXPECT_NEAR(wrapAngle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(wrapAngle(-kPi), kPi, 1e-12);
}
