#include <gtest/gtest.h>

#include <cmath>

#include "ispace_mapshare/eval/evaluation.h"

using namespace ispace_mapshare;

TEST(Evaluation, TrajectoryErrorByHand) {
  // Estimate 0.1 m off in x at t=1, 0.2 m off in y at t=2; t=3 has no truth within 0.02 s.
  const std::vector<TimedPose> truth{{1.0, {0, 0, 0}}, {2.0, {1, 0, 0}}, {3.5, {2, 0, 0}}};
  const std::vector<TimedPose> est{{1.0, {0.1, 0, 0}}, {2.01, {1, 0.2, 0.1}}, {3.0, {5, 5, 0}}};
  const TrajectoryError e = trajectoryError(est, truth);
  EXPECT_EQ(e.matched, 2u);
  EXPECT_NEAR(e.ate_rmse, std::sqrt((0.01 + 0.04) / 2.0), 1e-9);
  EXPECT_NEAR(e.max_xy, 0.2, 1e-9);
  EXPECT_NEAR(e.final_xy, 0.2, 1e-9);
  EXPECT_NEAR(e.final_yaw, 0.1, 1e-9);
  EXPECT_EQ(trajectoryError(est, {}).matched, 0u);
  // A truth whose lines are not in stamp order (a TUM file need not be): the same figures.
  const std::vector<TimedPose> shuffled{truth[2], truth[0], truth[1]};
  const TrajectoryError s = trajectoryError(est, shuffled);
  EXPECT_EQ(s.matched, 2u);
  EXPECT_DOUBLE_EQ(s.ate_rmse, e.ate_rmse);
  EXPECT_DOUBLE_EQ(s.final_xy, e.final_xy);
  EXPECT_DOUBLE_EQ(s.ate_aligned, e.ate_aligned);
}

TEST(Evaluation, AlignedTrajectoryErrorRemovesTheGauge) {
  // A square path turned by 0.1 deg about the start: unaligned, the far corner is 1.4 cm off;
  // aligned, nothing. Plus 1 cm off in y at one pose: aligned, about that pose's share.
  std::vector<TimedPose> truth, est;
  const Pose2 turn{0, 0, deg2rad(0.1)};
  for (int k = 0; k < 40; ++k) {
    const double a = k < 10 ? k : 10, b = k < 10 ? 0 : k < 20 ? k - 10 : 10;
    const Pose2 p{0.8 * a, 0.8 * b, 0.0};
    truth.push_back({k * 0.5, p});
    est.push_back({k * 0.5, turn.compose(p)});
  }
  const TrajectoryError e = trajectoryError(est, truth);
  EXPECT_GT(e.ate_rmse, 0.005);
  EXPECT_NEAR(e.ate_aligned, 0.0, 1e-9);
  est[5].second.y += 0.01;
  const TrajectoryError f = trajectoryError(est, truth);
  EXPECT_GT(f.ate_aligned, 0.001);
  EXPECT_LT(f.ate_aligned, 0.01 / std::sqrt(40.0) + 1e-4);
}

// A map bent by 2 deg about the robot's start: a sensor estimated right in it is 0.35 m off in the
// start's frame, right after the whole path's alignment and in the map around it; a sensor 5 cm
// off in the map around it stays 5 cm off; too few poses nearby give no local figure.
TEST(Evaluation, SensorErrorInTheMapAroundIt) {
  const Pose2 bend{0.0, 0.0, deg2rad(2.0)};
  std::vector<TimedPose> truth, est;
  for (int k = 0; k <= 100; ++k) {
    const Pose2 p{0.1 * k, 0.0, 0.0};
    truth.push_back({static_cast<double>(k), p});
    est.push_back({static_cast<double>(k), bend.compose(p)});
  }
  const Pose2 sensor{10.0, 1.0, 1.0};
  const Pose2 right = bend.compose(sensor);
  EXPECT_GT(poseError(right, sensor).xy, 0.3);
  PoseError local, aligned;
  ASSERT_TRUE(localSensorError(right, sensor, est, truth, 3.0, local));
  ASSERT_TRUE(localSensorError(right, sensor, est, truth, 1e9, aligned));
  EXPECT_LT(local.xy, 1e-9);
  EXPECT_LT(local.yaw, 1e-9);
  EXPECT_LT(aligned.xy, 1e-9);
  const Pose2 off = bend.compose(Pose2{10.0, 1.05, 1.0});
  ASSERT_TRUE(localSensorError(off, sensor, est, truth, 3.0, local));
  EXPECT_NEAR(local.xy, 0.05, 1e-9);
  EXPECT_FALSE(localSensorError(right, {30.0, 30.0, 0.0}, est, truth, 3.0, local));
}

TEST(Evaluation, Percentiles) {
  EXPECT_DOUBLE_EQ(percentile({3, 1, 2}, 50), 2.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 0), 1.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 100), 4.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 50), 2.5);
  EXPECT_DOUBLE_EQ(percentile({}, 50), 0.0);
}

TEST(Evaluation, TheOdometrysCalibrationIsReportedAndAHeldErrorIsNull) {
  ReplayReport r;
  r.mode = "proposed";
  r.refinement.ran = true;
  r.refinement.odom_estimated = true;
  r.refinement.odom_drift = deg2rad(0.8), r.refinement.odom_drift_std = deg2rad(0.25);
  r.refinement.odom_rotation_scale_error = -0.02, r.refinement.odom_rotation_scale_error_std = 0.01;
  // The scale held (0 and no std-dev): null in report.json, "held" in report.md, never "0 %".
  const std::string json = reportJson(r);
  EXPECT_NE(json.find("\"scale_error_pct\": null, \"scale_error_std_pct\": null"), std::string::npos)
      << json;
  EXPECT_NE(json.find("\"heading_drift_deg_per_m\": 0.8"), std::string::npos) << json;
  EXPECT_NE(json.find("\"rotation_scale_error_pct\": -2,"), std::string::npos) << json;
  const std::string md = reportMarkdown(r, {});
  EXPECT_NE(md.find("distances read (held at 0), the heading drifts +0.800 deg per metre (+- 0.250), "
                    "rotations read -2.00 % (+- 1.00)"),
            std::string::npos)
      << md;
  r.refinement.odom_estimated = false;  // not estimated (off, or a path too short): no entry
  EXPECT_EQ(reportJson(r).find("odometry_calibration"), std::string::npos);
}

TEST(Evaluation, ReportsCarryEverySensorTheErrorAndTheFigures) {
  ReplayReport r;
  r.mode = "proposed";
  r.seed = 3;
  CalibrationEntry e;
  e.id = 7;
  e.frame = "sensor_7";
  e.pose = {1, 2, 0.5};
  e.state = SensorState::kConverged;
  r.calibration.sensors.push_back(e);
  SensorStatus st;
  st.config.id = 7;
  r.sensors.push_back(st);
  r.truth[7] = {1.03, 2.0, 0.5};
  const std::string json = reportJson(r);
  EXPECT_NE(json.find("\"mode\": \"proposed\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"frame\": \"sensor_7\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"xy_m\": 0.03"), std::string::npos) << json;
  const std::string md = reportMarkdown(r, {"map_sensors.png"});
  EXPECT_NE(md.find("| 7 | converged |"), std::string::npos) << md;
  EXPECT_NE(md.find("0.0300"), std::string::npos) << md;
  EXPECT_NE(md.find("![map_sensors.png](map_sensors.png)"), std::string::npos) << md;
}
