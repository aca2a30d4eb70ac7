// The robot as a calibration target: a sensor placed from its detections of the robot alone,
// its clock offset recovered, a person walking by rejected.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/robot_target.h"

namespace ispace_mapshare {
namespace {

struct SimRun {
  std::vector<std::pair<double, Pose2>> traj;  ///< the robot, 20 Hz
  std::vector<RobotCandidate> candidates;      ///< the sensor's, 10 Hz, stamped by its clock
  std::vector<std::pair<double, Point2>> person;  ///< where the person was (robot time)
  std::vector<double> stamps;                     ///< every scan of the sensor (its clock)
};

/** The robot drives a loop through the L-shaped room (both directions of several lines) while a
 * person walks back and forth; the sensor's clock is \a offset ahead. For each \a decoys,
 * another person walks the robot's path shifted by it, in step with the robot, until
 * \a decoys_until (s). */
SimRun simulateRun(const Pose2& sensor, double offset, bool robot_visible = true,
                   const std::vector<Point2>& decoys = {}, double decoys_until = 1e9) {
  const World2D w = synthetic::lShapedRoom();
  const LocalMap::ConstPtr map = synthetic::buildLocalMap(w, sensor, 30, 3, false);
  const auto robotAt = synthetic::robotOnLoop;
  SimRun run;
  RobotDetectionParams p;
  std::mt19937_64 rng(11);
  Pose2 pose;
  for (int k = 0; robotAt(0.05 * k, pose); ++k) run.traj.push_back({0.05 * k, pose});
  const double end = run.traj.back().first;
  for (double t = 0.0; t < end; t += 0.1) {
    robotAt(t, pose);
    const std::vector<Segment> body =
        robot_visible ? synthetic::robotBody(pose) : std::vector<Segment>{};
    // A person walks back and forth between (6.5, 2.5) and (1.0, 5.0), 1 m/s.
    const double u = std::fmod(t / 6.0, 2.0), f = u < 1.0 ? u : 2.0 - u;
    const Point2 person{6.5 - 5.5 * f, 2.5 + 2.5 * f};
    std::vector<Circle> people{{person, 0.2}};
    for (const Point2& d : decoys)
      if (t < decoys_until) people.push_back({{pose.x + d.x, pose.y + d.y}, 0.2});
    run.person.push_back({t, person});
    const LaserScan2D scan = simulateScan(w, sensor, synthetic::fixedSensorSpec(), &rng, t + offset,
                                          &people, &body);
    for (auto& c : extractRobotCandidates(scan, *map, p)) run.candidates.push_back(c);
    run.stamps.push_back(scan.stamp);
  }
  return run;
}

/** One scan of \a sensor with the robot's body at \a robot, stamped \a stamp: its candidates
 * and its stamp into \a run. */
void observe(const World2D& w, const Pose2& sensor, const LocalMap& map, const Pose2& robot,
             double stamp, std::mt19937_64& rng, SimRun& run) {
  const RobotDetectionParams p;
  const std::vector<Segment> body = synthetic::robotBody(robot, p.footprint);
  const LaserScan2D scan =
      simulateScan(w, sensor, synthetic::fixedSensorSpec(), &rng, stamp, nullptr, &body);
  for (auto& c : extractRobotCandidates(scan, map, p)) run.candidates.push_back(c);
  run.stamps.push_back(scan.stamp);
}

RobotMotionAt motionOf(const SimRun& run) {
  return [&run](double t, Pose2& pose, Pose2* vel) {
    Pose2 v;
    const bool ok = trajectoryMotionAt(run.traj, t, pose, v);
    if (vel) *vel = v;
    return ok;
  };
}

/** \a f is an ok fit from the search, within \a xy (m) and \a yaw_deg of \a sensor. */
void expectSearchFitAt(const RobotTargetFit& f, const Pose2& sensor, double xy, double yaw_deg) {
  EXPECT_TRUE(f.ok) << f.message;
  EXPECT_TRUE(f.from_search);
  const PoseError e = poseError(f.pose, sensor);
  EXPECT_LT(e.xy, xy);
  EXPECT_LT(rad2deg(e.yaw), yaw_deg);
}

TEST(RobotTarget, TrajectoryMotionInterpolatesAndRefusesGaps) {
  const std::vector<std::pair<double, Pose2>> traj{{0.0, {0, 0, 0}}, {1.0, {1, 0, 0.2}},
                                                   {3.0, {2, 0, 0.2}}};
  Pose2 p, v;
  ASSERT_TRUE(trajectoryMotionAt(traj, 0.5, p, v, 1.5));
  EXPECT_NEAR(p.yaw, 0.1, 1e-12);
  EXPECT_NEAR(v.yaw, 0.2, 1e-12);
  EXPECT_NEAR(v.x, std::hypot(1.0, 0.0) * std::cos(0.0) * 1.0, 0.02);
  EXPECT_FALSE(trajectoryMotionAt(traj, 2.0, p, v, 1.5));  // across a 2 s gap
  EXPECT_FALSE(trajectoryMotionAt(traj, -0.1, p, v, 1.5));
  EXPECT_FALSE(trajectoryMotionAt(traj, 3.1, p, v, 1.5));
  EXPECT_FALSE(trajectoryMotionAt(traj, std::nan(""), p, v, 1.5));
  // A refined path steps 1 cm at a keyframe (t = 1.0) between samples 0.05 s apart: the
  // velocity is the motion's over +-0.25 s, not the step's 0.6 m/s.
  std::vector<std::pair<double, Pose2>> stepped;
  for (int k = 0; k <= 40; ++k)
    stepped.push_back({0.05 * k, {0.4 * 0.05 * k + (k >= 20 ? 0.01 : 0.0), 0.0, 0.0}});
  ASSERT_TRUE(trajectoryMotionAt(stepped, 0.975, p, v, 1.0));
  EXPECT_NEAR(v.x, 0.4, 0.05);
}

TEST(RobotTarget, PreparedTrajectoryGivesTrajectoryMotionAtsValuesBitForBit) {
  // A winding path with uneven steps, a repeated stamp (a zero span) and a gap over max_gap.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> step(0.01, 0.12), turn(-0.4, 0.4);
  std::vector<std::pair<double, Pose2>> traj;
  double t = 0.0;
  Pose2 q{1.0, -2.0, 3.0};
  for (int k = 0; k < 400; ++k) {
    t += k == 100 ? 0.0 : k == 250 ? 0.8 : step(rng);
    q = q.compose({0.4 * step(rng), 0.02 * turn(rng), turn(rng)});
    traj.push_back({t, q});
  }
  const double gap = 0.5;
  const TrajectoryMotion prepared(traj, gap);
  std::uniform_real_distribution<double> when(-1.0, t + 1.0);
  std::vector<double> queries{traj.front().first, traj.back().first, traj[100].first,
                              traj[250].first - 0.1, std::nan(""), traj[37].first};
  for (int k = 0; k < 5000; ++k) queries.push_back(when(rng));
  size_t inside = 0;
  for (const double u : queries) {
    Pose2 p1, v1, p2, v2, p3;
    const bool ok = trajectoryMotionAt(traj, u, p1, v1, gap);
    ASSERT_EQ(prepared(u, p2, &v2), ok) << u;
    ASSERT_EQ(prepared(u, p3, nullptr), ok) << u;
    if (!ok) continue;
    ++inside;
    for (const auto& [a, b] : {std::make_pair(p1, p2), std::make_pair(p1, p3),
                               std::make_pair(v1, v2)}) {
      EXPECT_EQ(a.x, b.x) << u;
      EXPECT_EQ(a.y, b.y) << u;
      EXPECT_EQ(a.yaw, b.yaw) << u;
    }
  }
  EXPECT_GT(inside, 4000u);  // most queries on the path, some off it and in its gap
  EXPECT_LT(inside, queries.size());
}

TEST(RobotTarget, NoGuessPoseAndClockOffsetFromTheRobotAlone) {
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  for (const double offset : {0.0, 0.08, -0.15}) {
    SCOPED_TRACE(offset);
    const SimRun run = simulateRun(sensor, offset);
    const RobotTargetFit f = fitSensorToRobot(run.candidates, motionOf(run), {});
    ASSERT_TRUE(f.ok) << f.message;
    expectSearchFitAt(f, sensor, 0.01, 0.3);
    EXPECT_NEAR(f.clock_offset, offset, 0.01);
    // The loop turns in view, so an offset shows; a clock that is not off is held at 0 (an offset
    // explains the detections no better than 0).
    EXPECT_EQ(f.clock_observable, offset != 0.0);
    EXPECT_GE(f.detections, 100u);
    EXPECT_LT(f.rms, 0.02);
    EXPECT_GT(f.spread, 4.0);
    // The person is a candidate too (its size fits) but never a detection of the robot.
    size_t person_candidates = 0;
    for (const auto& c : run.candidates) {
      const Point2 q = sensor.transform(c.centroid);
      for (const auto& [t, pp] : run.person)
        if (std::abs(t + offset - c.stamp) < 1e-6 && dist2(q, pp) < 0.3 * 0.3) ++person_candidates;
    }
    EXPECT_GT(person_candidates, 20u);
    for (size_t k : f.inliers) {  // every detection is the robot (a person may touch it)
      const RobotCandidate& c = run.candidates[k];
      const Point2 q = sensor.transform(c.centroid);
      Pose2 robot, vel;
      ASSERT_TRUE(trajectoryMotionAt(run.traj, c.stamp - offset, robot, vel));
      EXPECT_LT(std::sqrt(dist2(q, {robot.x, robot.y})), 0.4) << "at " << c.stamp;
    }
    EXPECT_GT(f.coverage, 0.8);
  }
}

TEST(RobotTarget, TheClockOffsetStaysWithinItsBound) {
  // The sensor's clock 0.15 s off, the fit allowed 0.1 s: the offset found is at most the bound
  // (the fits' solver projects its steps onto it), its std-dev finite.
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const SimRun run = simulateRun(sensor, -0.15);
  RobotDetectionParams p;
  p.max_clock_offset = 0.1;
  const Pose2 guess{0.32, 0.28, deg2rad(46.0)};
  const RobotTargetFit f = fitSensorToRobot(run.candidates, motionOf(run), p, &guess);
  EXPECT_LE(std::abs(f.clock_offset), 0.1 + 1e-9);
  EXPECT_TRUE(std::isfinite(f.clock_offset_std));
  // Allowed the full offset, the same detections give it back.
  p.max_clock_offset = 0.3;
  const RobotTargetFit g = fitSensorToRobot(run.candidates, motionOf(run), p, &guess);
  ASSERT_TRUE(g.ok) << g.message;
  EXPECT_NEAR(g.clock_offset, -0.15, 0.01);
}

TEST(RobotTarget, AGuessIsKeptWhenTheRobotFitsItAndReplacedWhenNot) {
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const SimRun run = simulateRun(sensor, 0.08);
  const Pose2 near{0.35, 0.27, deg2rad(46.0)};
  const RobotTargetFit a = fitSensorToRobot(run.candidates, motionOf(run), {}, &near);
  ASSERT_TRUE(a.ok) << a.message;
  EXPECT_FALSE(a.from_search);
  EXPECT_LT(poseError(a.pose, sensor).xy, 0.01);
  EXPECT_NEAR(a.clock_offset, 0.08, 0.01);
  const Pose2 wrong{4.0, 4.0, 1.0};  // a filter's wrong mode: the search takes over
  const RobotTargetFit b = fitSensorToRobot(run.candidates, motionOf(run), {}, &wrong);
  ASSERT_TRUE(b.ok) << b.message;
  EXPECT_TRUE(b.from_search);
  EXPECT_LT(poseError(b.pose, sensor).xy, 0.01);
}

TEST(RobotTarget, ASensorThatSeesTheRobotThroughADoorOnly) {
  // A sensor in a room sees the corridor through a 0.9 m door: the robot at one distance, its
  // centre always beyond the farthest of its near faces (the coverage once counted no scan in
  // view, and refused the fit).
  World2D w;
  w.addSegment({-6, 0}, {6, 0});
  for (const double s : {-1.0, 1.0}) {
    w.addSegment({s * 0.45, 2.0}, {s * 6.0, 2.0});
    w.addSegment({s * 0.45, 2.1}, {s * 2.0, 2.1});
    w.addSegment({s * 0.45, 2.0}, {s * 0.45, 2.1});
    w.addSegment({s * 2.0, 2.1}, {s * 2.0, 4.7});
  }
  w.addSegment({-2.0, 4.7}, {2.0, 4.7});
  const Pose2 sensor{0.0, 4.35, -kPi / 2};
  const LocalMap::ConstPtr map = synthetic::buildLocalMap(w, sensor, 30, 3, false);
  RobotDetectionParams p;
  SimRun run;
  for (int k = 0; k <= 300; ++k) run.traj.push_back({0.05 * k, {-3.0 + 0.02 * k, 1.0, 0.0}});
  std::mt19937_64 rng(5);
  for (double t = 0.0; t <= 15.0; t += 0.1)
    observe(w, sensor, *map, {-3.0 + 0.4 * t, 1.0, 0.0}, t, rng, run);
  ASSERT_GE(run.candidates.size(), 15u);
  const RobotTargetFit f = fitSensorToRobot(run.candidates, motionOf(run), p, nullptr,
                                            lineOfSight(map, p.footprint.radius()), run.stamps);
  ASSERT_TRUE(f.ok) << f.message;
  EXPECT_LT(poseError(f.pose, sensor).xy, 0.03);
  EXPECT_GT(f.in_view_scans, 10u);
  EXPECT_GT(f.coverage, 0.7);
}

TEST(RobotTarget, AStraightPassCannotTellTheClock) {
  // The robot passes once, straight at 0.4 m/s, in front of a sensor whose clock is 0.1 s
  // ahead: an offset and a shift along the pass explain the detections alike. The clock is held
  // at 0 and the pose is off along the pass by what the offset makes (0.04 m), not by whatever
  // the path's jitter would pick (it picked up to 0.3 s, 0.12 m, in the random buildings).
  World2D w;
  w.addSegment({-8, 0}, {8, 0});
  w.addSegment({-8, 2.2}, {8, 2.2});
  const Pose2 sensor{0.0, 0.3, kPi / 2};
  const LocalMap::ConstPtr map = synthetic::buildLocalMap(w, sensor, 30, 3, false);
  RobotDetectionParams p;
  SimRun run;
  std::mt19937_64 rng(9);
  std::normal_distribution<double> jitter(0.0, 0.003);  // the SLAM path's own noise
  for (int k = 0; k <= 400; ++k)
    run.traj.push_back({0.05 * k, {-4.0 + 0.02 * k + jitter(rng), 1.1 + jitter(rng), 0.0}});
  const double offset = 0.1;
  for (double t = 0.0; t <= 20.0; t += 0.1)
    observe(w, sensor, *map, {-4.0 + 0.4 * t, 1.1, 0.0}, t + offset, rng, run);
  const RobotTargetFit f = fitSensorToRobot(run.candidates, motionOf(run), p, nullptr,
                                            lineOfSight(map, p.footprint.radius()), run.stamps);
  ASSERT_TRUE(f.ok) << f.message;
  EXPECT_FALSE(f.clock_observable);
  EXPECT_EQ(f.clock_offset, 0.0);
  EXPECT_NEAR(f.velocity.x, 0.4, 0.02);
  EXPECT_NEAR(f.velocity.y, 0.0, 0.02);
  // Held at 0, a scan stamped t is paired with the robot at t, 0.1 s after the scan was taken:
  // the sensor comes out 0.04 m ahead along the pass.
  EXPECT_NEAR(f.pose.x - sensor.x, 0.4 * offset, 0.015);
  EXPECT_NEAR(f.pose.y, sensor.y, 0.01);
  EXPECT_LT(rad2deg(std::abs(wrapAngle(f.pose.yaw - sensor.yaw))), 0.5);
}

TEST(RobotTarget, APoseWhoseViewTheRobotCrossedUnseenIsRefused) {
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const SimRun run = simulateRun(sensor, 0.0);
  // A check of the true pose: the robot seen wherever it should be.
  const RobotTargetFit a =
      fitSensorToRobot(run.candidates, motionOf(run), {}, &sensor, {}, run.stamps, false);
  EXPECT_TRUE(a.ok) << a.message;
  EXPECT_FALSE(a.from_search);
  EXPECT_GT(a.coverage, 0.8);
  // A wrong pose (a static match elsewhere): the robot crossed its view in many scans, unseen;
  // without search the check does not go looking for the right pose.
  const Pose2 wrong{7.5, 0.5, deg2rad(135.0)};
  const RobotTargetFit b =
      fitSensorToRobot(run.candidates, motionOf(run), {}, &wrong, {}, run.stamps, false);
  EXPECT_FALSE(b.ok);
  EXPECT_FALSE(b.from_search);
  EXPECT_GE(b.in_view_scans, 20u);
  EXPECT_LT(b.coverage, 0.3);
  EXPECT_LT(poseError(b.pose, wrong).xy, 0.5);
}

// Unseen: many scans in view and rarely detected, or half as many and never.
TEST(RobotTarget, UnseenNeedsEnoughScansInView) {
  const RobotDetectionParams p;  // 20 scans, 30 %
  const auto unseen = [&p](size_t n, double coverage) {
    RobotTargetFit v;
    v.in_view_scans = n;
    v.coverage = coverage;
    return robotUnseen(v, p);
  };
  EXPECT_TRUE(unseen(25, 0.2));
  EXPECT_FALSE(unseen(25, 0.5));
  EXPECT_FALSE(unseen(19, 0.1));  // a few scans seen of too few in view: no verdict
  EXPECT_TRUE(unseen(19, 0.0));   // the intel room sensor relocated 25 m off: never seen
  EXPECT_TRUE(unseen(10, 0.0));
  EXPECT_FALSE(unseen(9, 0.0));
  EXPECT_FALSE(unseen(0, 0.0));
}

TEST(RobotTarget, ADecoyThatOutscoresTheRobotInTheSearchIsNotTheFit) {
  // Two people walk the robot's path 0.7 m aside, side by side and in step: with the sensor
  // 0.7 m off, both are where the robot is, twice the robot's score, so the search ranks that
  // pose first. Refined on the footprint it explains fewer detections than the next
  // hypothesis, the sensor's (with the first hypothesis alone the fit came out 0.75 m off and
  // ok; on a sparse view among many people, 0.3 m / 7 deg off with 43 % coverage, where the
  // third hypothesis refined to 1 cm).
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const SimRun run = simulateRun(sensor, 0.0, true, {{-0.22, 0.7}, {0.22, 0.7}});
  const RobotTargetFit f = fitSensorToRobot(run.candidates, motionOf(run), {});
  expectSearchFitAt(f, sensor, 0.02, 0.3);
  EXPECT_GT(f.coverage, 0.7);
}

TEST(RobotTarget, AGuessThatOnlyAPersonAgreesWithGivesWayToTheSearch) {
  // For the first 12 s a person walks the robot's path 0.7 m aside, in step; the guess is
  // 0.7 m off, where that person's centres fall on the robot's trajectory (as a filter slid
  // along a corridor agrees with a few of many people's candidates by chance: measured on
  // plain corridors, 10-62 % coverage, no fit). Refined from the guess the robot is then
  // missed in most of the scans where it should be seen; the search finds the sensor.
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const Point2 shift{0.0, 0.7};
  const SimRun run = simulateRun(sensor, 0.0, true, {shift}, 12.0);
  const Pose2 guess{sensor.x - shift.x, sensor.y - shift.y, sensor.yaw};
  expectSearchFitAt(fitSensorToRobot(run.candidates, motionOf(run), {}, &guess), sensor, 0.02, 0.3);
}

TEST(RobotTarget, OnlyPeopleOrTheWrongTrajectoryGiveNoFit) {
  const Pose2 sensor{0.3, 0.3, deg2rad(45.0)};
  const SimRun people_only = simulateRun(sensor, 0.0, /*robot_visible=*/false);
  const RobotTargetFit a = fitSensorToRobot(people_only.candidates, motionOf(people_only), {});
  EXPECT_FALSE(a.ok);
  EXPECT_FALSE(a.message.empty());
  // The robot's trajectory 5 s late: nothing agrees with it.
  SimRun run = simulateRun(sensor, 0.0);
  for (auto& s : run.traj) s.first += 5.0;
  const RobotTargetFit b = fitSensorToRobot(run.candidates, motionOf(run), {});
  EXPECT_FALSE(b.ok) << b.detections << " detections, coverage " << b.coverage << ", spread "
                     << b.spread << ", rms " << b.rms;
  EXPECT_FALSE(fitSensorToRobot({}, motionOf(run), {}).ok);
}

}  // namespace
}  // namespace ispace_mapshare
