// Fixed sensors in a real building (sim/log_world.h): the structure read back from scans, the
// sensors mounted on its walls, their scans with the robot in view.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ispace_mapshare/sim/log_world.h"

using namespace ispace_mapshare;

namespace {

/** An L-shaped floor: a 20 x 3 m corridor and a 3 x 12 m one off its end, a pillar, an alcove. */
World2D lFloor() {
  World2D w;
  w.addPolyline({{0, 0}, {20, 0}, {20, 12}, {17, 12}, {17, 3}, {0, 3}}, true);
  w.addCircle({8, 2.4}, 0.2);
  w.addBox(12, 0.3, 1.0, 0.6);
  return w;
}

/** The robot's drive along the floor: base poses every 0.1 m (yaw along the path). */
std::vector<Pose2> lPath() {
  std::vector<Pose2> p;
  for (double x = 1.0; x <= 18.5; x += 0.1) p.push_back({x, 1.5, 0.0});
  for (double y = 1.6; y <= 11.0; y += 0.1) p.push_back({18.5, y, kPi / 2});
  return p;
}

LaserSpec robotLaser() {
  LaserSpec s;
  s.fov = deg2rad(270.0);
  s.beams = 541;
  s.range_max = 30.0;
  s.noise_sigma = 0.01;
  return s;
}

}  // namespace

// The walls come back where they are; a person who walked along the corridor is not structure.
TEST(LogWorld, StructureFromScansMatchesTheBuilding) {
  const World2D truth = lFloor();
  const std::vector<Pose2> path = lPath();
  std::mt19937_64 rng(5);
  std::vector<LaserScan2D> scans;
  for (size_t k = 0; k < path.size(); ++k) {
    // A person 2 m ahead of the robot, walking with it.
    const std::vector<Circle> person{{{path[k].x + (k < 175 ? 2.0 : 0.0),
                                       path[k].y + (k < 175 ? 0.6 : 2.0)},
                                      0.2}};
    scans.push_back(simulateScan(truth, path[k], robotLaser(), &rng, 0.0, &person));
  }
  LogOccupancyParams p;
  std::vector<int> hits;
  const GridMap g = structureMap(occupancyFromScans(path, scans, p, &hits), hits, p);
  World2D built;
  addStructureCells(built, g);
  // Rays from places the robot never was agree with the true building.
  size_t agree = 0, total = 0;
  for (const Pose2& o : {Pose2{5, 1.0, 0.3}, Pose2{15, 2.2, 2.0}, Pose2{18.0, 8.0, -1.0}})
    for (int b = 0; b < 360; b += 3) {
      const double want = truth.raycast({o.x, o.y}, deg2rad(b), 30.0);
      const double got = built.raycast({o.x, o.y}, deg2rad(b), 30.0);
      ++total;
      if (std::isfinite(want) && std::fabs(got - want) < 0.08) ++agree;
    }
  EXPECT_GE(static_cast<double>(agree) / total, 0.9) << agree << " of " << total;
  // Where the person walked (2 m ahead of the robot, y = 2.1) no structure is left.
  for (double x = 4.0; x < 16.0; x += 0.5) {
    if (std::fabs(x - 8.0) < 0.5 || std::fabs(x - 12.0) < 0.8) continue;  // pillar, cabinet
    EXPECT_GT(built.raycast({x, 1.5}, kPi / 2, 3.0), 1.35) << "a ghost of the person at x = " << x;
  }
  // Wrong sizes and nothing in range are named errors.
  EXPECT_THROW(occupancyFromScans(path, {}, p), std::invalid_argument);
  EXPECT_THROW(structureMap(g, {}, p), std::invalid_argument);
  std::vector<LaserScan2D> none(path.size(), scans.front());
  for (auto& s : none) std::fill(s.ranges.begin(), s.ranges.end(), std::nanf(""));
  EXPECT_THROW(occupancyFromScans(path, none, p), std::invalid_argument);
}

// Each sensor hangs on a wall, faces open space, sees the robot's path, keeps its distance from
// the others; the same seed gives the same sensors.
TEST(LogWorld, SensorsAreMountedOnWallsFacingOpenSpace) {
  const World2D truth = lFloor();
  const std::vector<Pose2> path = lPath();
  std::mt19937_64 rng(7);
  std::vector<LaserScan2D> scans;
  for (const Pose2& o : path) scans.push_back(simulateScan(truth, o, robotLaser(), &rng));
  LogOccupancyParams occ;
  std::vector<int> hits;
  const GridMap g = structureMap(occupancyFromScans(path, scans, occ, &hits), hits, occ);
  World2D built;
  addStructureCells(built, g);
  WallMountParams p;
  p.sensors = 4;
  p.min_separation = 5.0;
  LaserSpec urg = defaultFixedLaser().spec;
  const std::vector<WallMount> m = mountSensorsOnWalls(built, g, path, urg, p, 1);
  ASSERT_EQ(m.size(), 4u);
  for (size_t k = 0; k < m.size(); ++k) {
    const Pose2& s = m[k].pose;
    // Behind it, the wall within 0.3 m; ahead, at least a metre of open space.
    EXPECT_LT(truth.raycast({s.x, s.y}, s.yaw + kPi, 5.0), 0.45) << k;
    EXPECT_GT(truth.raycast({s.x, s.y}, s.yaw, 5.0), 1.0) << k;
    EXPECT_GE(m[k].path_in_view, p.min_path_in_view);
    EXPECT_GE(m[k].returns, p.min_returns);
    for (size_t j = 0; j < k; ++j)
      EXPECT_GE(std::hypot(s.x - m[j].pose.x, s.y - m[j].pose.y), p.min_separation);
  }
  const auto again = mountSensorsOnWalls(built, g, path, urg, p, 1);
  const auto other = mountSensorsOnWalls(built, g, path, urg, p, 2);
  ASSERT_EQ(again.size(), m.size());
  EXPECT_EQ(again[0].pose.x, m[0].pose.x);
  EXPECT_EQ(again[3].pose.yaw, m[3].pose.yaw);
  ASSERT_FALSE(other.empty());
  EXPECT_TRUE(other[0].pose.x != m[0].pose.x || other[0].pose.y != m[0].pose.y);
  // Asked for more than the floor holds at that separation: fewer, never a bad place.
  p.sensors = 50;
  const auto many = mountSensorsOnWalls(built, g, path, urg, p, 1);
  EXPECT_GT(many.size(), 4u);
  EXPECT_LT(many.size(), 50u);
}

// Parallel walls only: degenerate; a corner in view: well conditioned.
TEST(LogWorld, ViewConditioningTellsACorridorFromACorner) {
  World2D corridor;
  corridor.addSegment({-50, 0}, {50, 0});
  corridor.addSegment({-50, 2.4}, {50, 2.4});
  const LaserSpec urg = defaultFixedLaser().spec;
  const Pose2 in_corridor{0.0, 0.15, kPi / 2};
  EXPECT_LT(viewConditioning(simulateScan(corridor, in_corridor, urg, nullptr), in_corridor), 0.02);
  World2D room;
  room.addPolyline({{0, 0}, {4, 0}, {4, 3}, {0, 3}}, true);
  const Pose2 in_room{2.0, 0.15, kPi / 2};
  EXPECT_GT(viewConditioning(simulateScan(room, in_room, urg, nullptr), in_room), 0.2);
}

TEST(LogWorld, InterpolatePoseAcrossTheYawWrap) {
  const std::vector<TimedPose> t{{10.0, {0, 0, deg2rad(170)}}, {12.0, {2, 4, deg2rad(-170)}}};
  const Pose2 mid = interpolatePose(t, 11.0);
  EXPECT_NEAR(mid.x, 1.0, 1e-12);
  EXPECT_NEAR(mid.y, 2.0, 1e-12);
  EXPECT_NEAR(std::fabs(rad2deg(mid.yaw)), 180.0, 1e-9);
  EXPECT_EQ(interpolatePose(t, 0.0).x, 0.0);   // clamped before the start ...
  EXPECT_EQ(interpolatePose(t, 99.0).y, 4.0);  // ... and after the end
  EXPECT_THROW(interpolatePose({}, 1.0), std::invalid_argument);
}

// The sensors scan at their rate over the whole span, in time order, stamped by their own clocks;
// the robot's body is in a scan when it passes, the static view otherwise (with fresh noise).
TEST(LogWorld, FixedSensorScansSeeTheRobotPass) {
  World2D w;
  w.addPolyline({{0, 0}, {20, 0}, {20, 3}, {0, 3}}, true);
  std::vector<FixedSensorConfig> sensors(2);
  sensors[0].laser = sensors[1].laser = defaultFixedLaser();
  sensors[0].actual = {10.0, 2.85, -kPi / 2};
  sensors[1].actual = {1.0, 0.15, kPi / 2};
  sensors[1].clock_offset = 0.08;
  // The robot drives along y = 1.5 from x = 2 to x = 18 in 16 s.
  const std::vector<TimedPose> truth{{100.0, {2.0, 1.5, 0.0}}, {116.0, {18.0, 1.5, 0.0}}};
  std::vector<std::pair<int, LaserScan2D>> out;
  const size_t n = simulateFixedSensors(w, sensors, truth, RobotFootprint::pioneer3dx(), 100.0,
                                        116.0, 3, [&](int k, const LaserScan2D& s) {
                                          out.emplace_back(k, s);
                                        });
  ASSERT_EQ(n, out.size());
  EXPECT_NEAR(static_cast<double>(n), 2 * 16 * 10.0, 2.0);
  double last = 0.0;
  int near_robot = 0;
  for (const auto& [k, s] : out) {
    const double t = s.stamp - sensors[k].clock_offset;
    EXPECT_GE(t, last);
    last = t;
    if (k != 0) continue;
    // Sensor 0 looks straight down at the robot's line: the centre beam ends on its body
    // (1.35 m - half its width) while the robot is below, on the far wall (2.85 m) otherwise.
    const double centre = s.ranges[s.ranges.size() / 2];
    const Pose2 robot = interpolatePose(truth, t);
    if (std::fabs(robot.x - 10.0) < 0.15) {
      EXPECT_NEAR(centre, 1.35 - 0.19, 0.05);
      ++near_robot;
    } else if (std::fabs(robot.x - 10.0) > 0.5) {
      EXPECT_NEAR(centre, 2.85, 0.05);
    }
  }
  EXPECT_GE(near_robot, 2);
  // Fresh noise: two scans of sensor 1 with the robot out of its reach (its cached static view)
  // differ, both near the far wall (2.85 m).
  std::vector<float> centre1;
  for (const auto& [k, s] : out)
    if (k == 1 && s.stamp > 110.0) centre1.push_back(s.ranges[s.ranges.size() / 2]);
  ASSERT_GE(centre1.size(), 2u);
  EXPECT_NE(centre1[0], centre1[1]);
  EXPECT_NEAR(centre1[0], 2.85, 0.05);
}
