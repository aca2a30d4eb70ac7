#include <gtest/gtest.h>

#include "ispace_mapshare/core/map_sharing.h"
#include "fixtures/synthetic_scene.h"

using namespace ispace_mapshare;

namespace {
// Sensor 0 in the L-shaped room, sensor 1 configured 50 m away (never visited).
std::vector<SensorConfig> configs(const Pose2& truth) {
  SensorConfig a;
  a.id = 0;
  a.frame = "sensor_0";
  a.has_initial_pose = true;
  a.initial_pose = {truth.x + 0.5, truth.y - 0.4, truth.yaw + deg2rad(8)};
  a.sigma_xy = 0.7;
  a.sigma_yaw = deg2rad(10);
  a.monitoring_range = 5.0;
  SensorConfig b = a;
  b.id = 1;
  b.frame = "sensor_1";
  b.initial_pose = {50, 50, 0};
  return {a, b};
}
}  // namespace

TEST(MapSharing, PipelineEstimatesVisitedSensorsAndLeavesOthersUnseen) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  MapSharingParams p;
  MapSharing ms(configs(truth), p);
  std::mt19937_64 rng(3);
  const LaserSpec spec = synthetic::fixedSensorSpec();
  for (int k = 0; k < 40; ++k) {
    const std::vector<Circle> person{synthetic::walkingPerson({1.0, 3.5}, {3.5, 1.0}, k, 40)};
    ms.addSensorScan(0, simulateScan(w, truth, spec, &rng, 0.1 * k, &person));
  }
  // A bad scan is counted and dropped with its reason.
  LaserScan2D bad;
  EXPECT_EQ(ms.addSensorScan(0, bad), ScanError::kEmpty);
  EXPECT_EQ(ms.status(0).rejected_scans, 1u);
  EXPECT_EQ(ms.status(1).scans, 0u);

  // The robot drives through the room: comparisons only every comparison_distance of travel.
  std::vector<std::pair<double, Pose2>> traj;
  size_t compared = 0;
  for (int k = 0; k < 120; ++k) {
    const Pose2 robot{1.0 + 0.02 * k, 1.0 + 0.02 * k, 0.8};
    const auto pts =
        scanToPoints(simulateScan(w, robot, synthetic::robotLaserSpec(), &rng), Pose2{}, 5.0);
    compared += ms.onRobotScan(k * 0.1, robot, pts).size();
    traj.push_back({k * 0.1, robot});
  }
  // 120 * 0.028 m of travel = 3.4 m -> one comparison per 0.5 m: 7.
  EXPECT_EQ(compared, 7u);
  EXPECT_EQ(ms.status(0).comparisons.size(), 7u);
  EXPECT_TRUE(ms.status(1).comparisons.empty());
  // The SLAM term gets the visited sensor only, with a confidence.
  const auto shared = ms.sensorsForSlam({1.5, 1.5, 0});
  ASSERT_EQ(shared.size(), 1u);
  EXPECT_EQ(shared[0].id, 0);
  EXPECT_GT(shared[0].confidence, 0.0);

  ms.finalize([&](double t, Pose2& out) {
    for (const auto& [s, q] : traj)
      if (std::fabs(s - t) < 1e-9) {
        out = q;
        return true;
      }
    return false;
  });
  const Calibration c = ms.calibration();
  ASSERT_EQ(c.sensors.size(), 2u);
  const PoseError e = poseError(c.sensors[0].pose, truth);
  EXPECT_LT(e.xy, 0.05);
  EXPECT_LT(rad2deg(e.yaw), 0.5);
  EXPECT_NE(c.sensors[0].state, SensorState::kUnseen);
  // Never visited: unseen, its initial guess and initial uncertainty, no slope.
  EXPECT_EQ(c.sensors[1].state, SensorState::kUnseen);
  EXPECT_EQ(c.sensors[1].pose.x, 50.0);
  EXPECT_NEAR(c.sensors[1].covariance(0, 0), 0.49, 1e-12);
  EXPECT_TRUE(std::isnan(c.sensors[1].slope_diff_deg));

  // Reset puts the sensor back to unseen around its guess.
  ms.resetSensor(0);
  EXPECT_EQ(ms.calibration().sensors[0].state, SensorState::kUnseen);
}

TEST(MapSharing, ModeNoneFeedsNothingToTheSlam) {
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  MapSharingParams p;
  p.mode = MapSharingMode::kNone;
  MapSharing ms(configs(truth), p);
  EXPECT_TRUE(ms.sensorsForSlam({1, 1, 0}).empty());
  MapSharingMode m;
  EXPECT_TRUE(parseMapSharingMode("count_only", m));
  EXPECT_EQ(m, MapSharingMode::kCountOnly);
  EXPECT_FALSE(parseMapSharingMode("best", m));
}

TEST(MapSharing, KeepsTheRobotsTrajectoryThinnedAndSeedsFromTheRobot) {
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  MapSharingParams p;
  p.max_trajectory_poses = 10;
  MapSharing ms(configs(truth), p);
  for (int k = 0; k < 25; ++k) ms.onRobotScan(0.1 * k, {0.1 * k, 0.0, 0.0}, {});
  ms.onRobotScan(1.0, {9, 9, 0}, {});  // not after the last: not a trajectory pose
  ms.onRobotScan(3.0, {std::nan(""), 0, 0}, {});
  const auto& traj = ms.robotTrajectory();
  ASSERT_LE(traj.size(), 10u);
  ASSERT_GE(traj.size(), 5u);
  EXPECT_DOUBLE_EQ(traj.back().first, 2.4);  // the newest stays
  for (size_t k = 1; k < traj.size(); ++k) EXPECT_LT(traj[k - 1].first, traj[k].first);
  // A pose from the robot's detections: the sensor is seen there, its area anchored there.
  EXPECT_EQ(ms.calibration().sensors[1].state, SensorState::kUnseen);
  const Pose2 seed{49.0, 51.0, 0.5};
  ms.seedFromRobot(1, seed, 0.1, 0.03, 2.0);
  const CalibrationEntry e = ms.calibration().sensors[1];
  EXPECT_EQ(e.state, SensorState::kTracking);
  EXPECT_LT(poseError(e.pose, seed).xy, 1e-12);
  EXPECT_NEAR(e.covariance(0, 0), 0.01, 1e-12);
  EXPECT_EQ(ms.status(1).robot_seeds, 1);
  ms.resetSensor(1);
  EXPECT_EQ(ms.status(1).robot_seeds, 0);
  EXPECT_EQ(ms.calibration().sensors[1].state, SensorState::kUnseen);
}

TEST(MapSharing, ASeedFromTheSearchAnchorsTheAreaAtItsModesAndDropsScansFromElsewhere) {
  const World2D w = synthetic::lShapedRoom();
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  SensorConfig c = configs(truth)[0];
  c.has_initial_pose = false;  // no guess: compared wherever the robot is, until placed
  MapSharing ms({c}, MapSharingParams{});
  std::mt19937_64 rng(4);
  for (int k = 0; k < 20; ++k)
    ms.addSensorScan(0, simulateScan(w, truth, synthetic::fixedSensorSpec(), &rng, 0.1 * k));
  const auto scanAt = [&](const Pose2& robot) {
    return scanToPoints(simulateScan(w, robot, synthetic::robotLaserSpec(), &rng), Pose2{}, 5.0);
  };
  const Pose2 far{30.0, 30.0, 0.0};  // the robot elsewhere (the room's scan, as a look-alike)
  EXPECT_EQ(ms.onRobotScan(1.0, far, scanAt({1.5, 1.5, 0.3})).size(), 1u);
  ASSERT_EQ(ms.storedScans(0).size(), 1u);
  const Pose2 second{20.0, 0.0, 1.0};
  ms.seedFromSearch(0, {truth, second}, 0.1, 0.03);
  EXPECT_EQ(ms.status(0).search_seeds, 1);
  EXPECT_TRUE(ms.storedScans(0).empty());  // taken 40 m from both modes
  EXPECT_EQ(ms.calibration().sensors[0].state, SensorState::kTracking);
  // In the area of either mode, not elsewhere.
  EXPECT_TRUE(ms.onRobotScan(2.0, {33.0, 30.0, 0.0}, scanAt({1.5, 1.5, 0.3})).empty());
  EXPECT_EQ(ms.onRobotScan(3.0, {1.5, 1.5, 0.3}, scanAt({1.5, 1.5, 0.3})).size(), 1u);
  EXPECT_EQ(ms.onRobotScan(4.0, {21.0, 0.5, 0.3}, scanAt({1.5, 1.5, 0.3})).size(), 1u);
  // The robot's detections win over the search: its modes no longer anchor the area.
  ms.seedFromRobot(0, truth, 0.1, 0.03, 5.0);
  EXPECT_TRUE(ms.status(0).search_modes.empty());
  EXPECT_TRUE(ms.onRobotScan(6.0, {20.0, 1.0, 0.3}, scanAt({1.5, 1.5, 0.3})).empty());
  EXPECT_THROW(ms.seedFromSearch(0, {}, 0.1, 0.03), std::invalid_argument);
  ms.resetSensor(0);
  EXPECT_EQ(ms.status(0).search_seeds, 0);
}

TEST(MapSharing, AGuessLooserThanTheMonitoringRangeIsNoGuess) {
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  std::vector<SensorConfig> c = configs(truth);
  c[0].sigma_xy = 5.5;  // the monitoring range is 5 m
  c[1].sigma_xy = 5.0;  // as wide as the range: still a guess
  const MapSharing ms(c, MapSharingParams{});
  EXPECT_FALSE(ms.status(0).config.has_initial_pose);
  EXPECT_TRUE(ms.status(1).config.has_initial_pose);
}
