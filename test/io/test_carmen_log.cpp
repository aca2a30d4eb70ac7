// CARMEN logs: the message types the importer reads, the angles, the "corrected" test, errors.
#include <gtest/gtest.h>

#include <algorithm>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/carmen_log.h"

using namespace ispace_mapshare;

namespace {
std::string flaser(int n, double x, double y, double th, double ox, double oy, double oth,
                   double t) {
  std::string s = "FLASER " + std::to_string(n);
  for (int k = 0; k < n; ++k) s += " " + std::to_string(1.0 + 0.01 * k);
  char tail[200];
  std::snprintf(tail, sizeof(tail), " %g %g %g %g %g %g %g host %g\n", x, y, th, ox, oy, oth, t, t);
  return s + tail;
}
}  // namespace

TEST(CarmenLog, ReadsFlaserOdomParamAndSkipsOtherTypes) {
  const std::string text = "# a comment\nPARAM robot_frontlaser_offset 0.1 nohost 0\n" +
                           flaser(180, 1, 2, 0.5, 3, 4, 0.25, 10.0) + "NEFF 14.8\n" +
                           "ODOM 3 4 0.25 0 0 0 10.01 host 10.01\n" +
                           flaser(181, 0, 0, 0, 0, 0, 0, 10.2);
  const CarmenLog log = parseCarmenLog(text, "mem");
  ASSERT_EQ(log.scans.size(), 2u);
  EXPECT_EQ(log.odometry.size(), 1u);
  EXPECT_EQ(log.skipped_lines, 1u);
  EXPECT_DOUBLE_EQ(log.frontlaser_offset, 0.1);
  const CarmenScan& a = log.scans[0];
  EXPECT_EQ(a.ranges.size(), 180u);
  EXPECT_FLOAT_EQ(a.ranges[179], 2.79f);
  EXPECT_DOUBLE_EQ(a.laser_pose.y, 2.0);
  EXPECT_DOUBLE_EQ(a.robot_pose.yaw, 0.25);
  EXPECT_DOUBLE_EQ(a.stamp, 10.0);
  // 180 readings over 180 deg: 1 deg apart from -90 (the last at +89); 181: -90 .. +90.
  EXPECT_NEAR(rad2deg(a.angle_min), -90.0, 1e-9);
  EXPECT_NEAR(rad2deg(a.angle_increment), 1.0, 1e-9);
  EXPECT_NEAR(rad2deg(log.scans[1].angle_min + 180 * log.scans[1].angle_increment), 90.0, 1e-9);
  EXPECT_FALSE(log.odometryEqualsLaserPose());
}

TEST(CarmenLog, ResolutionParamSetsTheFieldOfView) {
  const std::string text =
      "PARAM laser_front_laser_resolution 0.5 x 0\n" + flaser(360, 0, 0, 0, 0, 0, 0, 1);
  const CarmenLog log = parseCarmenLog(text, "mem");
  EXPECT_NEAR(rad2deg(log.scans[0].angle_increment), 0.5, 1e-9);
  EXPECT_NEAR(rad2deg(log.scans[0].angle_min), -90.0, 1e-9);
}

TEST(CarmenLog, ReadsRobotLaser1WithItsOwnGeometryAndMount) {
  // type start fov res max acc mode n=3 r r r m=0 laser(3) robot(3) tv rv fsd ssd axis ts host lts
  const std::string text =
      "ROBOTLASER1 0 -1.5 3.0 1.5 30.0 0.01 0 3 1.0 2.0 3.0 0 1.2 0 0 1 0 0 0 0 0 0 0 5.5 host "
      "5.5\n";
  const CarmenLog log = parseCarmenLog(text, "mem");
  ASSERT_EQ(log.scans.size(), 1u);
  const CarmenScan& s = log.scans[0];
  EXPECT_DOUBLE_EQ(s.angle_min, -1.5);
  EXPECT_DOUBLE_EQ(s.angle_increment, 1.5);
  EXPECT_DOUBLE_EQ(s.max_range, 30.0);
  EXPECT_DOUBLE_EQ(s.laser_pose.x, 1.2);
  EXPECT_DOUBLE_EQ(s.robot_pose.x, 1.0);
  EXPECT_DOUBLE_EQ(s.stamp, 5.5);
  EXPECT_TRUE(s.has_laser_offset);
}

TEST(CarmenLog, MalformedLinesNameFileAndLine) {
  const std::string good = flaser(3, 0, 0, 0, 0, 0, 0, 1);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"FLASER 5 1 2 3\n", "mem:2: FLASER"},  // too few fields
      {"FLASER 3 1 2 x 0 0 0 0 0 0 1 h 1\n", "'x' is not a finite number"},
      {"FLASER -3 1 2 3\n", "not a count"},
      {"FLASER 1 1 0 0 0 0 0 0 1 h 1\n", "at least 2 readings"},
      {"FLASER 3 1 2 nan 0 0 0 0 0 0 1 h 1\n", "not a finite number"},
      {"ODOM 1 2\n", "mem:2: ODOM"},
      {"PARAM lonely\n", "PARAM"},
  };
  for (const auto& [line, what] : bad) {
    try {
      parseCarmenLog(good + line, "mem");
      ADD_FAILURE() << "accepted: " << line;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  }
}

TEST(CarmenLog, CorrectedExcerptFromGzip) {
  const CarmenLog log = readCarmenLog(std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                                      "/test/fixtures/carmen/intel_excerpt.log.gz");
  EXPECT_EQ(log.scans.size(), 40u);
  EXPECT_GT(log.odometry.size(), 0u);
  EXPECT_TRUE(log.odometryEqualsLaserPose());  // the corrected trajectory in both
  EXPECT_EQ(log.scans[0].ranges.size(), 180u);
  for (size_t k = 1; k < log.scans.size(); ++k)
    EXPECT_GT(log.scans[k].stamp, log.scans[k - 1].stamp);
  EXPECT_THROW(readCarmenLog("/nonexistent/log.gz"), ConfigError);
}

// GMapping's corrected logs keep the wheel odometry: before each scan the odometry at its stamp,
// after it an ODOM line stamped 0 with the corrected pose, and from there the odometry re-anchored
// at it. The chain of increments is the robot's own odometry; a step the log has no odometry line
// for is flagged.
namespace {
std::string odomLine(const Pose2& p, double t) {
  char b[160];
  std::snprintf(b, sizeof(b), "ODOM %.9f %.9f %.9f 0 0 0 %.6f host %.6f\n", p.x, p.y, p.yaw, t, t);
  return b;
}
/** \a n scans 1 s apart; the wheels say `step` each time, the corrected poses differ; no odometry
 * line before the scans in \a gaps. */
std::string gmappingLog(size_t n, const Pose2& step, const std::vector<size_t>& gaps) {
  std::string text;
  Pose2 anchor{5.0, -2.0, 1.0}, raw{40.0, 7.0, -2.0};  // the raw frame before the first scan
  for (size_t k = 0; k < n; ++k) {
    const double t = 10.0 + k;
    const Pose2 at = k == 0 ? raw : anchor.compose(step);  // re-anchored odometry at the scan
    if (std::find(gaps.begin(), gaps.end(), k) == gaps.end()) text += odomLine(at, t);
    const Pose2 c{0.9 * k, 0.3 * std::sin(k), 0.07 * k};  // the corrected pose
    text += flaser(180, c.x, c.y, c.yaw, c.x, c.y, c.yaw, t) + odomLine(c, 0.0);
    anchor = c;
  }
  return text;
}
}  // namespace

TEST(CarmenLog, RecoversTheRobotsOwnOdometryFromACorrectedLog) {
  const Pose2 step{1.0, 0.05, 0.1};
  std::string why;
  std::vector<bool> measured;
  const CarmenLog log = parseCarmenLog(gmappingLog(12, step, {5}), "mem");
  EXPECT_EQ(log.scans[1].odometry_before, 3u);
  const std::vector<Pose2> own = recoverLogOdometry(log, &measured, &why);
  ASSERT_EQ(own.size(), 12u) << why;
  for (size_t k = 1; k < own.size(); ++k) {
    EXPECT_EQ(measured[k], k != 5) << k;
    if (!measured[k]) continue;
    const Pose2 d = own[k - 1].inverse().compose(own[k]);
    EXPECT_NEAR(d.x, step.x, 1e-6) << k;
    EXPECT_NEAR(d.y, step.y, 1e-6) << k;
    EXPECT_NEAR(d.yaw, step.yaw, 1e-6) << k;
  }
  // Too many scans without odometry just before them: not recovered, and why.
  EXPECT_TRUE(recoverLogOdometry(parseCarmenLog(gmappingLog(12, step, {2, 5, 8}), "mem"),
                                 nullptr, &why)
                  .empty());
  EXPECT_NE(why.find("9 of 12 scans have an ODOM line within 0.1 s"), std::string::npos) << why;
  // A raw log (no anchors): not this form either.
  EXPECT_TRUE(recoverLogOdometry(parseCarmenLog(flaser(180, 0, 0, 0, 0, 0, 0, 1) +
                                                    "ODOM 0 0 0 0 0 0 1 host 1\n" +
                                                    flaser(180, 1, 0, 0, 1, 0, 0, 2),
                                                "mem"),
                                 nullptr, &why)
                  .empty());
  EXPECT_NE(why.find("anchoring"), std::string::npos) << why;
}
