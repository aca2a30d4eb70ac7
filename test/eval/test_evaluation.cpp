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
}

TEST(Evaluation, Percentiles) {
  EXPECT_DOUBLE_EQ(percentile({3, 1, 2}, 50), 2.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 0), 1.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 100), 4.0);
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 50), 2.5);
  EXPECT_DOUBLE_EQ(percentile({}, 50), 0.0);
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
