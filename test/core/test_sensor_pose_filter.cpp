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
