#include <gtest/gtest.h>

#include "ispace_mapshare/core/sensor_pose_filter.h"
#include "fixtures/synthetic_scene.h"

using namespace ispace_mapshare;

namespace {
struct Scene {
  World2D world = synthetic::lShapedRoom();
  Pose2 truth{0.3, 0.3, deg2rad(45)};
  LocalMap::ConstPtr map =
      synthetic::buildLocalMap(world, truth, 40, 21, true, {1.0, 3.5}, {3.5, 1.0});
  // The robot drives through the room; one comparison per pose.
  std::vector<Pose2> path() const {
    std::vector<Pose2> p;
    for (int k = 0; k < 12; ++k)
      p.push_back({1.2 + 0.45 * k * 0.5, 1.0 + 0.25 * k, 0.6 + 0.05 * k});
    return p;
  }
};

PoseError runFilter(const Scene& sc, uint64_t seed, int updates, SensorPoseFilter* out = nullptr) {
  SensorPoseFilterParams p;
  p.seed = seed;
  SensorPoseFilter f(p);
  // Initial guess 1.0 m and 10 deg off.
  const Pose2 guess{sc.truth.x + 0.6, sc.truth.y - 0.8, sc.truth.yaw + deg2rad(10)};
  f.initAround(guess, 0.7, deg2rad(10));
  std::mt19937_64 rng(seed * 7 + 1);
  const auto path = sc.path();
  for (int k = 0; k < updates; ++k) {
    const Circle person{{2.5 + 0.1 * k, 2.0}, 0.2};
    const std::vector<Circle> people{person};
    f.update(*sc.map, synthetic::robotScanWorld(sc.world, path[k % path.size()], rng, &people), k);
  }
  if (out) *out = f;
  return poseError(f.estimate().mean, sc.truth);
}
}  // namespace

TEST(SensorPoseFilter, ConvergesFromOneMetreTenDegreesOff) {
  Scene sc;
  int ok = 0;
  std::string log;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    const PoseError e = runFilter(sc, seed, 10);
    const bool good = e.xy < 0.10 && rad2deg(e.yaw) < 1.0;
    ok += good;
    log += "seed " + std::to_string(seed) + ": " + std::to_string(e.xy) + " m, " +
           std::to_string(rad2deg(e.yaw)) + " deg\n";
  }
  EXPECT_GE(ok, 9) << log;
}

TEST(SensorPoseFilter, DeterministicPerSeed) {
  Scene sc;
  SensorPoseFilter a, b;
  runFilter(sc, 3, 4, &a);
  runFilter(sc, 3, 4, &b);
  ASSERT_EQ(a.particles().size(), b.particles().size());
  for (size_t i = 0; i < a.particles().size(); ++i) {
    EXPECT_EQ(a.particles()[i].pose.x, b.particles()[i].pose.x);
    EXPECT_EQ(a.particles()[i].pose.yaw, b.particles()[i].pose.yaw);
  }
}

TEST(SensorPoseFilter, ReportsStateAndCovariance) {
  Scene sc;
  SensorPoseFilter f;
  runFilter(sc, 2, 10, &f);
  EXPECT_EQ(f.estimate().state, SensorState::kConverged);
  EXPECT_EQ(f.estimate().comparisons, 10);
  EXPECT_EQ(f.history().size(), 10u);
  EXPECT_GT(f.estimate().matched_cells, 50);
  EXPECT_GT(f.estimate().match_ratio, 0.2);
  EXPECT_LT(std::sqrt(f.estimate().covariance(0, 0)), 0.05);
  EXPECT_GT(f.estimate().covariance(0, 0), 0.0);
}

TEST(SensorPoseFilter, RejectsScansThatDoNotOverlap) {
  Scene sc;
  SensorPoseFilter f;
  f.initAround(sc.truth, 0.3, deg2rad(5));
  EXPECT_EQ(f.state(), SensorState::kUnseen);
  // A robot scan taken in another building far away.
  World2D other;
  other.addBox(50, 50, 3, 3);
  std::mt19937_64 rng(1);
  const auto rec = f.update(*sc.map, synthetic::robotScanWorld(other, {50, 50, 0}, rng));
  EXPECT_FALSE(rec.accepted);
  EXPECT_EQ(f.estimate().accepted, 0);
  EXPECT_NE(f.state(), SensorState::kConverged);
}

TEST(SensorPoseFilter, BadInitThrows) {
  SensorPoseFilter f;
  EXPECT_THROW(f.initAround({std::nan(""), 0, 0}, 0.1, 0.1), std::invalid_argument);
  EXPECT_THROW(f.initAround({0, 0, 0}, -1.0, 0.1), std::invalid_argument);
  Scene sc;
  EXPECT_THROW(f.update(*sc.map, {}), std::logic_error);
  SensorPoseFilterParams p;
  p.num_particles = 0;
  EXPECT_THROW(SensorPoseFilter{p}, std::invalid_argument);
}

TEST(SensorPoseFilter, ReseedFromTwoModesKeepsTheOneTheScansAgreeWith) {
  Scene sc;
  SensorPoseFilter f;
  runFilter(sc, 4, 2, &f);
  ASSERT_EQ(f.estimate().comparisons, 2);
  const Pose2 wrong{sc.truth.x + 2.0, sc.truth.y + 1.0, sc.truth.yaw + deg2rad(90)};
  f.reseed({wrong, sc.truth}, 0.05, deg2rad(1.0));
  // Each mode is a particle, the counts are kept, and the state starts again.
  ASSERT_EQ(f.particles().size(), 30u);
  EXPECT_LT(poseError(f.particles()[0].pose, wrong).xy, 1e-12);
  EXPECT_LT(poseError(f.particles()[1].pose, sc.truth).xy, 1e-12);
  EXPECT_EQ(f.estimate().comparisons, 2);
  EXPECT_EQ(f.state(), SensorState::kTracking);
  size_t near_wrong = 0, near_truth = 0;
  for (const Particle& p : f.particles()) {
    near_wrong += poseError(p.pose, wrong).xy < 0.3;
    near_truth += poseError(p.pose, sc.truth).xy < 0.3;
  }
  EXPECT_EQ(near_wrong + near_truth, 30u);  // drawn from the mixture only
  EXPECT_GE(near_wrong, 5u);
  EXPECT_GE(near_truth, 5u);
  std::mt19937_64 rng(9);
  const auto path = sc.path();
  for (int k = 0; k < 6; ++k)
    f.update(*sc.map, synthetic::robotScanWorld(sc.world, path[k], rng), 10 + k);
  const PoseError e = poseError(f.estimate().mean, sc.truth);
  EXPECT_LT(e.xy, 0.1);
  EXPECT_LT(rad2deg(e.yaw), 1.0);
  EXPECT_THROW(f.reseed({}, 0.1, 0.1), std::invalid_argument);
  EXPECT_THROW(f.reseed({Pose2{std::nan(""), 0, 0}}, 0.1, 0.1), std::invalid_argument);
  EXPECT_THROW(f.reseed({sc.truth}, -1.0, 0.1), std::invalid_argument);
}

namespace {
/** A 40 m plain corridor, 2 m wide, along x; a sensor on its wall looks across it (its static
 * view cannot tell where along the corridor it is). The robot drives along the middle at
 * 0.5 m/s; the sensor scans at 10 Hz and sees its body, and a person walking the other way. */
struct CorridorRun {
  World2D w;
  Pose2 sensor{0.0, 0.3, kPi / 2};
  LocalMap::ConstPtr map;
  CorridorRun() {
    w.addSegment({-20, 0}, {20, 0});
    w.addSegment({-20, 2}, {20, 2});
    map = synthetic::buildLocalMap(w, sensor, 40, 11, false);
  }
  static Pose2 robotAt(double t) { return {-3.0 + 0.5 * t, 1.0, 0.0}; }
  /** One comparison every second (0.5 m) for 12 s; \a sightings off: the static view only.
   * \a hide_robot: the sensor sees the person only (the robot hidden). */
  PoseError run(bool sightings, const Pose2& guess, bool hide_robot = false,
                SensorPoseFilter* out = nullptr) const {
    SensorPoseFilterParams p;
    p.seed = 4;
    p.sighting.enabled = sightings;
    SensorPoseFilter f(p);
    f.initAround(guess, 0.5, deg2rad(3.0));
    RobotDetectionParams dp;
    std::mt19937_64 rng(9);
    for (int k = 1; k <= 12; ++k) {
      std::vector<RobotSighting> sg;
      for (int j = 0; j < 10; ++j) {
        const double t = k - 1 + 0.1 * j;
        const Pose2 robot = robotAt(t);
        const std::vector<Segment> body = synthetic::robotBody(robot, dp.footprint);
        const std::vector<Circle> person{{{2.0 - 0.6 * t, 1.4}, 0.2}};
        const LaserScan2D scan = simulateScan(w, sensor, synthetic::fixedSensorSpec(), &rng, t,
                                              &person, hide_robot ? nullptr : &body);
        RobotSighting s;
        s.robot = robot;
        s.velocity = {0.5, 0.0, 0.0};
        for (const RobotCandidate& c : extractRobotCandidates(scan, *map, dp))
          s.candidates.push_back(c.points);
        if (!s.candidates.empty()) sg.push_back(s);
      }
      f.update(*map, synthetic::robotScanWorld(w, robotAt(k), rng), k, sg);
    }
    if (out) *out = f;
    return poseError(f.estimate().mean, sensor);
  }
};
}  // namespace

TEST(SensorPoseFilter, TheRobotsSightingsPlaceASensorAlongAPlainCorridor) {
  const CorridorRun c;
  const Pose2 guess{c.sensor.x + 0.4, c.sensor.y + 0.05, c.sensor.yaw + deg2rad(1.0)};
  SensorPoseFilter with;
  const PoseError e = c.run(true, guess, false, &with);
  EXPECT_LT(e.xy, 0.05);
  EXPECT_LT(rad2deg(e.yaw), 0.5);
  const auto explained = [](const SensorPoseFilter& f) {
    int n = 0, of = 0;
    for (const ComparisonRecord& h : f.history()) n += h.sightings_explained, of += h.sightings;
    return std::make_pair(n, of);
  };
  EXPECT_GT(explained(with).first, 0.8 * explained(with).second);
  EXPECT_GE(explained(with).second, 100);
  // The static view alone cannot hold it along the corridor (its alignment slides).
  const PoseError without = c.run(false, guess);
  EXPECT_GT(without.xy, 0.25);
  // A person the sensor sees while the robot is hidden is not taken for the robot (the robot's
  // pose at each scan puts no candidate near its outline): the sensor is not placed by it.
  SensorPoseFilter hidden;
  const PoseError h = c.run(true, guess, true, &hidden);
  EXPECT_GE(explained(hidden).second, 100);
  EXPECT_LT(explained(hidden).first, 0.05 * explained(hidden).second);  // where it passes the robot
  EXPECT_GT(h.xy, 0.25);
}

TEST(SensorPoseFilter, BadSightingParametersAreNamed) {
  SensorPoseFilterParams p;
  p.sighting.sigma = 0.0;
  try {
    SensorPoseFilter f(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("sigma"), std::string::npos) << e.what();
  }
  p.sighting.enabled = false;  // not used: not checked
  EXPECT_NO_THROW(SensorPoseFilter{p});
}
