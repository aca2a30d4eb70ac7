// The robot's detections used while the robot maps: a sensor without a guess, and a filter in a
// wrong mode, are started again at the pose the robot's body gives; a right estimate is left alone
// and people alone seed nothing.
#include <gtest/gtest.h>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/live_robot_fit.h"

namespace ispace_mapshare {
namespace {

const Pose2 kSensor{0.3, 0.3, deg2rad(45.0)};

SensorConfig noGuess() {
  SensorConfig c;
  c.id = 0;
  c.frame = "sensor_0";
  c.has_initial_pose = false;
  c.monitoring_range = 5.0;
  return c;
}

/** The robot drives the loop (its poses at 20 Hz, no robot scans: no comparisons) while the
 * sensor scans at 10 Hz, seeing the robot's body (if \a robot_visible) and a person walking
 * back and forth; the live fits run after every robot pose. Returns their events. */
std::vector<LiveRobotFitEvent> drive(MapSharing& ms, LiveRobotFitter& live, bool robot_visible,
                                     double until = 1e9) {
  const World2D w = synthetic::lShapedRoom();
  std::mt19937_64 rng(5);
  for (int k = 0; k < 20; ++k)  // the local map first, from an empty room
    ms.addSensorScan(0, simulateScan(w, kSensor, synthetic::fixedSensorSpec(), &rng, -3.0 + 0.1 * k));
  std::vector<LiveRobotFitEvent> events;
  Pose2 robot;
  for (int k = 0; synthetic::robotOnLoop(0.05 * k, robot) && 0.05 * k < until; ++k) {
    const double t = 0.05 * k;
    ms.onRobotScan(t, robot, {});
    if (k % 2 == 0) {
      const double u = std::fmod(t / 6.0, 2.0), f = u < 1.0 ? u : 2.0 - u;
      const std::vector<Circle> people{{{6.5 - 5.5 * f, 2.5 + 2.5 * f}, 0.2}};
      const std::vector<Segment> body =
          robot_visible ? synthetic::robotBody(robot) : std::vector<Segment>{};
      ms.addSensorScan(0, simulateScan(w, kSensor, synthetic::fixedSensorSpec(), &rng, t, &people,
                                       &body));
    }
    for (auto& e : live.update(ms, t)) events.push_back(e);
  }
  return events;
}

TEST(LiveRobotFit, ASensorWithoutAGuessIsPlacedWhileTheRobotDrives) {
  MapSharing ms({noGuess()}, MapSharingParams{});
  LiveRobotFitter live;
  const std::vector<LiveRobotFitEvent> events = drive(ms, live, true);
  ASSERT_FALSE(events.empty());
  const SensorStatus& st = ms.status(0);
  // Seeded once, then every later check agrees: the filter is not started again and again.
  EXPECT_EQ(st.robot_seeds, 1);
  EXPECT_EQ(live.seeds(), 1u);
  EXPECT_GE(live.fits(), 3u);
  EXPECT_TRUE(events.back().ok);
  EXPECT_FALSE(events.back().seeded);
  const CalibrationEntry e = ms.calibration().sensors.at(0);
  const PoseError err = poseError(e.pose, kSensor);
  EXPECT_LT(err.xy, 0.03);
  EXPECT_LT(rad2deg(err.yaw), 0.5);
  EXPECT_NE(e.state, SensorState::kUnseen);
  // The filter's prior is the seed: its particles stay around it.
  ASSERT_NE(ms.filter(0), nullptr);
  for (const Particle& p : ms.filter(0)->particles())
    EXPECT_LT(poseError(p.pose, kSensor).xy, 0.6);
}

TEST(LiveRobotFit, AFilterInAWrongModeIsStartedAgainAtTheRobotsPose) {
  MapSharing ms({noGuess()}, MapSharingParams{});
  const Pose2 wrong{4.0, 4.0, 1.0};
  ms.seedFromRobot(0, wrong, 0.1, 0.03, -5.0);  // as a filter converged on a mirror pose
  LiveRobotFitter live;
  const std::vector<LiveRobotFitEvent> events = drive(ms, live, true);
  size_t seeded = 0;
  for (const auto& e : events)
    if (e.seeded) {
      ++seeded;
      if (seeded == 1) {
        EXPECT_LT(poseError(e.before, wrong).xy, 1e-9);
      }
    }
  EXPECT_EQ(seeded, 1u);
  EXPECT_EQ(ms.status(0).robot_seeds, 2);
  EXPECT_LT(poseError(ms.calibration().sensors.at(0).pose, kSensor).xy, 0.03);
}

TEST(LiveRobotFit, AGuessBoundsTheSeedToThreeOfItsSigmas) {
  for (const double off : {0.5, 4.0}) {
    SCOPED_TRACE(off);
    SensorConfig c = noGuess();
    c.has_initial_pose = true;
    c.initial_pose = {kSensor.x + off, kSensor.y, kSensor.yaw};
    c.sigma_xy = 0.5;  // 3 sigmas: 1.5 m
    MapSharing ms({c}, MapSharingParams{});
    LiveRobotFitter live;
    const std::vector<LiveRobotFitEvent> events = drive(ms, live, true);
    bool refused = false;
    for (const auto& e : events) refused |= e.ok && e.message == "beyond 3 sigmas of the initial guess";
    if (off < 1.5) {
      EXPECT_GE(ms.status(0).robot_seeds, 1);
      EXPECT_LT(poseError(ms.calibration().sensors.at(0).pose, kSensor).xy, 0.03);
    } else {  // the robot's fit is 4 m from a guess said to be within 0.5 m: not used
      EXPECT_TRUE(refused);
      EXPECT_EQ(ms.status(0).robot_seeds, 0);
    }
  }
}

TEST(LiveRobotFit, PeopleAloneSeedNothing) {
  MapSharing ms({noGuess()}, MapSharingParams{});
  LiveRobotFitter live;
  const std::vector<LiveRobotFitEvent> events = drive(ms, live, /*robot_visible=*/false);
  EXPECT_FALSE(events.empty());  // fits were tried: the person is a candidate
  for (const auto& e : events) {
    EXPECT_FALSE(e.ok);
    EXPECT_FALSE(e.message.empty());
  }
  EXPECT_EQ(ms.status(0).robot_seeds, 0);
  EXPECT_EQ(ms.calibration().sensors.at(0).state, SensorState::kUnseen);
  // Failed fits back off: at most one per interval, doubling up to max_interval.
  EXPECT_LE(live.fits(), 8u);
}

TEST(LiveRobotFit, OffWhenDisabledOrWithoutDetectionAndBadParametersAreNamed) {
  MapSharingParams off;
  off.detection.enabled = false;
  MapSharing ms({noGuess()}, off);
  LiveRobotFitter live;
  EXPECT_TRUE(drive(ms, live, true, 20.0).empty());
  EXPECT_EQ(live.fits(), 0u);
  LiveRobotFitParams p;
  p.interval = std::nan("");
  EXPECT_THROW(LiveRobotFitter{p}, std::invalid_argument);
  p = {};
  p.max_interval = 1.0;  // below interval
  EXPECT_THROW(LiveRobotFitter{p}, std::invalid_argument);
  p = {};
  p.seed_sigma_xy = -0.1;
  EXPECT_THROW(LiveRobotFitter{p}, std::invalid_argument);
  p = {};
  p.enabled = false;
  MapSharing ms2({noGuess()}, MapSharingParams{});
  LiveRobotFitter disabled(p);
  EXPECT_TRUE(drive(ms2, disabled, true, 20.0).empty());
}

}  // namespace
}  // namespace ispace_mapshare
