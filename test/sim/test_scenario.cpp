#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "ispace_mapshare/sim/scenario.h"

using namespace ispace_mapshare;

namespace {
std::string packageDir() { return ISPACE_MAPSHARE_SOURCE_DIR; }

ScenarioConfig straightLine(double length, const OdometryConfig& o) {
  ScenarioConfig c;
  c.world.addBox(0, 0, 100, 100);
  c.robot.waypoints = {{length, 0.0}};
  c.robot.odometry = o;
  c.robot.laser.rate = 1.0;
  c.lead_in = c.lead_out = 0.0;
  return c;
}

struct Recorder {
  std::vector<ScenarioEvent> events;
  std::vector<LaserScan2D> scans;
  void operator()(const ScenarioEvent& e) {
    events.push_back(e);
    if (e.scan) scans.push_back(*e.scan);
  }
};
}  // namespace

TEST(World, RayCastMatchesExactGeometry) {
  // A square room of half-size 3 around the origin, and a circle: closed forms.
  World2D w;
  w.addBox(0, 0, 6, 6);
  w.addCircle({0, 2.0}, 0.5);
  for (double a = -kPi; a < kPi; a += 0.01) {
    double expect = 3.0 / std::max(std::fabs(std::cos(a)), std::fabs(std::sin(a)));
    // Ray from the origin towards the circle centred at (0, 2): distance to its near side.
    const double b = 2.0 * std::sin(a), disc = b * b - (4.0 - 0.25);
    if (disc >= 0 && b > 0) expect = std::min(expect, b - std::sqrt(disc));
    EXPECT_NEAR(w.raycast({0, 0}, a, 10.0), expect, 1e-9) << "angle " << a;
  }
  EXPECT_TRUE(std::isinf(w.raycast({0, 0}, 0.0, 2.0)));  // beyond max range: no return
}

TEST(World, NoiselessScanEqualsExactRayCastWithin1mm) {
  World2D w;
  w.addBox(1.0, -0.5, 7, 5, 0.3);
  w.addCircle({2.0, 0.5}, 0.3);
  LaserSpec spec;
  spec.noise_sigma = 0.0;
  spec.range_max = 30.0;
  const Pose2 pose{0.4, -0.2, 0.7};
  const LaserScan2D s = simulateScan(w, pose, spec, nullptr);
  ASSERT_EQ(static_cast<int>(s.ranges.size()), spec.beams);
  EXPECT_EQ(validateScan(s), ScanError::kOk);
  // Independent check: intersect each beam with every primitive by brute force.
  for (int b = 0; b < spec.beams; ++b) {
    const double a = pose.yaw + s.angle_min + b * s.angle_increment;
    double best = std::numeric_limits<double>::infinity();
    for (const auto& seg : w.segments())
      best = std::min(best, raySegment({pose.x, pose.y}, std::cos(a), std::sin(a), seg));
    for (const auto& c : w.circles())
      best = std::min(best, rayCircle({pose.x, pose.y}, std::cos(a), std::sin(a), c));
    EXPECT_NEAR(s.ranges[b], best, 1e-3) << "beam " << b;
  }
}

TEST(World, LargeBuildingBucketsAgreeWithBruteForce) {
  const ScenarioConfig c = generateRandomBuilding(RandomBuildingParams{}, 5);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(0, 1);
  double x0, y0, x1, y1;
  c.world.bounds(x0, y0, x1, y1);
  for (int k = 0; k < 500; ++k) {
    const Point2 o{x0 + u(rng) * (x1 - x0), y0 + u(rng) * (y1 - y0)};
    const double a = 2 * kPi * u(rng);
    double best = std::numeric_limits<double>::infinity();
    for (const auto& s : c.world.segments())
      best = std::min(best, raySegment(o, std::cos(a), std::sin(a), s));
    for (const auto& ci : c.world.circles())
      best = std::min(best, rayCircle(o, std::cos(a), std::sin(a), ci));
    const double r = c.world.raycast(o, a, 1e6);
    if (std::isinf(best))
      EXPECT_TRUE(std::isinf(r));
    else
      EXPECT_NEAR(r, best, 1e-9);
  }
}

TEST(Scenario, DeterministicPerSeed) {
  const ScenarioConfig c = loadScenarioYaml(packageDir() + "/config/scenarios/paper_corridor.yaml");
  Recorder a, b, d;
  simulate(c, 3, std::ref(a));
  simulate(c, 3, std::ref(b));
  simulate(c, 4, std::ref(d));
  ASSERT_EQ(a.scans.size(), b.scans.size());
  ASSERT_GT(a.scans.size(), 1000u);
  bool same = true, differs = false;
  for (size_t i = 0; i < a.scans.size(); ++i) {
    same = same && a.scans[i].ranges == b.scans[i].ranges;
    differs = differs || a.scans[i].ranges != d.scans[i].ranges;
  }
  EXPECT_TRUE(same);
  EXPECT_TRUE(differs);
}

TEST(Scenario, PaperCorridorMatchesThePaper) {
  const ScenarioConfig c = loadScenarioYaml(packageDir() + "/config/scenarios/paper_corridor.yaml");
  ASSERT_EQ(c.sensors.size(), 4u);
  EXPECT_NEAR(c.sensors[2].actual.x, 8.105, 1e-12);
  EXPECT_NEAR(c.sensors[2].actual.y, -6.43, 1e-12);
  EXPECT_NEAR(std::fabs(rad2deg(c.sensors[2].actual.yaw)), 180.0, 1e-9);
  EXPECT_NEAR(c.sensors[0].config.initial_pose.y, -0.8, 1e-12);
  const RobotTrajectory t(c.robot, c.lead_in);
  EXPECT_NEAR(t.length(), 30.0, 3.0);  // "about 30 m"
  EXPECT_EQ(t.at(0).x, 0.0);
  // Fixed lasers are URG-04LX, the robot's a UTM-30LX.
  EXPECT_EQ(c.sensors[0].laser.spec.beams, 683);
  EXPECT_EQ(c.robot.laser.spec.beams, 1081);
  EXPECT_FALSE(c.people.empty());
  // The robot passes within 5 m of every sensor.
  for (const auto& s : c.sensors) {
    double dmin = 1e9;
    for (double tt = 0; tt < t.duration(); tt += 0.5) {
      const Pose2 p = t.at(tt);
      dmin = std::min(dmin, std::hypot(p.x - s.actual.x, p.y - s.actual.y));
    }
    EXPECT_LT(dmin, 2.0) << "sensor " << s.config.id;
  }
}

TEST(Scenario, OdometryDriftMatchesItsParameters) {
  OdometryConfig o;
  o.trans_pct = 2.0;
  o.rot_deg_per_m = 1.0;
  o.noise_xy = 0.0;
  o.noise_yaw_deg = 0.0;
  Recorder r;
  simulate(straightLine(10.0, o), 1, std::ref(r));
  const Pose2 last =
      r.events[r.events.size() - 1].type == ScenarioEvent::kOdometry ? r.events.back().pose : [&] {
        for (auto it = r.events.rbegin(); it != r.events.rend(); ++it)
          if (it->type == ScenarioEvent::kOdometry) return it->pose;
        return Pose2{};
      }();
  EXPECT_NEAR(rad2deg(last.yaw), 10.0, 1e-6);  // 1 deg/m over 10 m
  // Arc length of the odometry = 10.2 m (2 %), on a constant-curvature arc.
  const double chord = std::hypot(last.x, last.y);
  const double arc = chord * (last.yaw / 2) / std::sin(last.yaw / 2);
  EXPECT_NEAR(arc, 10.2, 1e-3);

  // Per-step noise: the spread of the final distance over many seeds ~ noise_xy * sqrt(steps).
  o.trans_pct = 0.0;
  o.rot_deg_per_m = 0.0;
  o.noise_xy = 0.002;
  std::vector<double> ends;
  for (uint64_t seed = 1; seed <= 60; ++seed) {
    Recorder rr;
    simulate(straightLine(4.0, o), seed, std::ref(rr));
    for (auto it = rr.events.rbegin(); it != rr.events.rend(); ++it)
      if (it->type == ScenarioEvent::kOdometry) {
        ends.push_back(it->pose.x);
        break;
      }
  }
  double m = 0, v = 0;
  for (double e : ends) m += e;
  m /= ends.size();
  for (double e : ends) v += (e - m) * (e - m);
  const double sd = std::sqrt(v / (ends.size() - 1));
  const double steps = 4.0 / 0.4 * 50.0;  // 10 s of motion at 50 Hz
  EXPECT_NEAR(m, 4.0, 0.01);
  EXPECT_NEAR(sd, 0.002 * std::sqrt(steps), 0.35 * 0.002 * std::sqrt(steps));
}

TEST(Scenario, PeopleAreSeenAndLeave) {
  PersonConfig p;
  p.waypoints = {{0, 0}, {4, 0}};
  p.speed = 1.0;
  p.loop = false;
  Point2 c;
  ASSERT_TRUE(personAt(p, 2.0, c));
  EXPECT_NEAR(c.x, 2.0, 1e-12);
  EXPECT_FALSE(personAt(p, 5.0, c));
  p.loop = true;
  ASSERT_TRUE(personAt(p, 5.0, c));  // ping-pong: back at x = 3
  EXPECT_NEAR(c.x, 3.0, 1e-12);
}

TEST(Scenario, MalformedYamlNamesTheKey) {
  auto key = [](const std::string& y) {
    try {
      parseScenarioYaml(y, "s.yaml");
    } catch (const ConfigError& e) {
      return e.key();
    }
    return std::string("(no error)");
  };
  const std::string base = "world: {segments: [[0, 0, 1, 0]]}\nrobot: {waypoints: [[1, 0]]}\n";
  EXPECT_EQ(key(base + "sensors: []\n"), "(no error)");
  EXPECT_EQ(key("robot: {waypoints: [[1, 0]]}\nsensors: []\n"), "world");
  EXPECT_EQ(key("world: {segments: [[0, 0, 1]]}\nrobot: {waypoints: [[1, 0]]}\nsensors: []\n"),
            "world.segments[0]");
  EXPECT_EQ(key(base + "sensors: [{id: 0, initial_pose: {x: 0, y: 0, yaw_deg: 0}}]\n"),
            "sensors[0].actual");
  EXPECT_EQ(key(base + "sensors: [{id: 0, actual: {x: 0, y: 0}, laser: {beams: 1}}]\n"),
            "sensors[0].laser.beams");
  EXPECT_EQ(key("world: {segments: [[0, 0, 1, 0]]}\nrobot: {waypoints: [[1, 0]], speed: "
                "-1}\nsensors: []\n"),
            "robot.speed");
  EXPECT_EQ(key(base + "sensors: []\npeople: [{waypoints: [[0, 0]], speed: fast}]\n"),
            "people[0].speed");
  EXPECT_EQ(key("world: {images: [{file: /nonexistent.pgm, origin: [0, 0]}]}\nrobot: {waypoints: "
                "[[1, 0]]}\nsensors: []\n"),
            "world.images[0].file");
}

TEST(Scenario, RandomBuildingScalesAndPassesEverySensor) {
  for (int n : {4, 20, 100}) {
    RandomBuildingParams p;
    p.sensors = n;
    const ScenarioConfig c = generateRandomBuilding(p, 1);
    ASSERT_EQ(static_cast<int>(c.sensors.size()), n);
    const RobotTrajectory t(c.robot, c.lead_in);
    for (const auto& s : c.sensors) {
      double dmin = 1e9;
      for (double tt = 0; tt < t.duration(); tt += 1.0) {
        const Pose2 q = t.at(tt);
        dmin = std::min(dmin, std::hypot(q.x - s.actual.x, q.y - s.actual.y));
      }
      EXPECT_LT(dmin, 4.0) << "sensor " << s.config.id << " of " << n;
      // The sensor stands in free space: it sees something within range.
      const double r = c.world.raycast({s.actual.x, s.actual.y}, s.actual.yaw, 30.0);
      EXPECT_GT(r, 0.2);
    }
  }
}

/** The returns of a noiseless scan from sensor \a s, in the world frame. */
std::vector<Point2> worldHits(const ScenarioConfig& c, const FixedSensorConfig& s) {
  LaserSpec spec = s.laser.spec;
  spec.noise_sigma = 0.0;
  const LaserScan2D scan = simulateScan(c.world, s.actual, spec, nullptr);
  std::vector<Point2> out;
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    if (!std::isfinite(scan.ranges[b])) continue;
    const double a = scan.angle_min + b * scan.angle_increment;
    out.push_back(s.actual.transform({scan.ranges[b] * std::cos(a), scan.ranges[b] * std::sin(a)}));
  }
  return out;
}

TEST(Scenario, RandomBuildingHardViews) {
  RandomBuildingParams p;
  p.sensors = 6;
  p.hard_views = true;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE(seed);
    const ScenarioConfig c = generateRandomBuilding(p, seed);
    ASSERT_EQ(c.sensors.size(), 6u);
    const RobotTrajectory t(c.robot, c.lead_in);
    for (const auto& s : c.sensors) {
      EXPECT_EQ(s.view, kHardViews[s.config.id % 6]) << "sensor " << s.config.id;
      const std::vector<Point2> hits = worldHits(c, s);
      const double beams = s.laser.spec.beams;
      double dmin = 1e9;
      for (double tt = 0; tt < t.duration(); tt += 0.25) {
        const Pose2 q = t.at(tt);
        dmin = std::min(dmin, std::hypot(q.x - s.actual.x, q.y - s.actual.y));
      }
      if (s.view == "plain_corridor") {
        // Two parallel walls and nothing else: every return on one of two lines (the lattice's
        // walls are axis-aligned).
        std::set<long> xs, ys;
        for (const Point2& q : hits) {
          xs.insert(std::lround(q.x * 100));
          ys.insert(std::lround(q.y * 100));
        }
        EXPECT_LE(std::min(xs.size(), ys.size()), 2u) << "sensor " << s.config.id;
        EXPECT_GT(hits.size(), 0.5 * beams);
      } else if (s.view == "sparse") {
        EXPECT_LT(hits.size(), 0.3 * beams);  // a pillar and a short wall
        EXPECT_GT(hits.size(), 10u);
        EXPECT_LT(dmin, s.laser.spec.range_max);  // the robot passes within its range
      } else if (s.view == "room") {
        // Its own room all round, the corridor through the door only.
        size_t far = 0;
        for (const Point2& q : hits) far += std::hypot(q.x - s.actual.x, q.y - s.actual.y) > 2.6;
        EXPECT_GT(far, 5u);
        EXPECT_LT(far, 0.15 * beams);
        EXPECT_GT(dmin, 3.0);
        EXPECT_LT(dmin, 4.0);
      } else if (s.view == "low_mount") {
        EXPECT_NEAR(dmin, 0.45, 0.05);
        for (const auto& pc : c.people) {  // nobody walks through it
          const bool horizontal = pc.waypoints[0].y == pc.waypoints[1].y;
          const double d = horizontal ? std::abs(pc.waypoints[0].y - s.actual.y)
                                      : std::abs(pc.waypoints[0].x - s.actual.x);
          EXPECT_GE(d, 0.35);
        }
      } else if (s.view == "clock_80ms") {
        EXPECT_DOUBLE_EQ(s.clock_offset, 0.08);
      }
    }
  }
}

TEST(Scenario, OccupancyImageWorldFollowsMapServerConventions) {
  // A 20 x 10 PGM (map_server: dark = occupied, row 0 = top) with a wall along its top row
  // and one occupied pixel at column 5, row 9 (the bottom row).
  const std::string pgm = "/tmp/ispace_mapshare_test_world.pgm";
  std::string img = "P5\n20 10\n255\n";
  std::string px(200, static_cast<char>(254));
  for (int c = 0; c < 20; ++c) px[c] = 0;
  px[9 * 20 + 5] = 0;
  writeFileAtomic(pgm, img + px);
  World2D w;
  addOccupancyImage(w, pgm, 0.5, {-1.0, -2.0});
  // Top row spans y in [-2 + 9 * 0.5, -2 + 10 * 0.5) = [2.5, 3.0): a ray up from (0, 0) hits it
  // at 2.5.
  EXPECT_NEAR(w.raycast({0.0, 0.0}, kPi / 2, 10.0), 2.5, 1e-9);
  // The bottom-row pixel at column 5: x in [1.5, 2.0), y in [-2.0, -1.5).
  EXPECT_NEAR(w.raycast({1.75, 0.0}, -kPi / 2, 10.0), 1.5, 1e-9);
  // negate: light pixels become occupied, the free area is now solid from y = -2.
  World2D n;
  addOccupancyImage(n, pgm, 0.5, {-1.0, -2.0}, 0.65, true);
  EXPECT_LT(n.raycast({-5.0, 0.2}, 0.0, 20.0), 4.01);
  EXPECT_THROW(addOccupancyImage(w, "/nonexistent.pgm", 0.5, {0, 0}), std::runtime_error);
}
