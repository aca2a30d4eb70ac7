// The joint refinement on hand-built problems with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/joint_refinement.h"
#include "ispace_mapshare/refine/sharing_refinement.h"

namespace ispace_mapshare {
namespace {

LaserSpec noiseless(LaserSpec s) {
  s.noise_sigma = 0.0;
  return s;
}

/** A keyframe at its true pose: noiseless scan in base_link, odometry = truth. */
RefineKeyframe keyframe(const World2D& w, const Pose2& truth, double stamp) {
  RefineKeyframe k;
  k.stamp = stamp;
  k.pose = truth;
  k.odom = truth;
  k.scan = scanToPoints(simulateScan(w, truth, noiseless(synthetic::robotLaserSpec()), nullptr));
  return k;
}

LocalMap::ConstPtr noiselessLocalMap(const World2D& w, const Pose2& sensor) {
  LocalMapBuilder b{LocalMapBuilderParams{}};
  for (int k = 0; k < 20; ++k)
    b.insertScan(
        simulateScan(w, sensor, noiseless(synthetic::fixedSensorSpec()), nullptr, 0.1 * k));
  return b.build();
}

TEST(JointRefinement, TwoKeyframesAndOneSensorRecovered) {
  World2D w;  // walls only, none parallel to another: every pose is observable
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  const Pose2 kf0{3.0, 2.0, 0.1}, kf1{3.8, 2.6, 0.45};
  const Pose2 sensor{7.0, 2.0, 3.0};
  std::vector<RefineKeyframe> kfs{keyframe(w, kf0, 0.0), keyframe(w, kf1, 1.0)};
  kfs[1].pose = {kf1.x + 0.08, kf1.y - 0.06, kf1.yaw + deg2rad(2.0)};  // the RBPF's error
  RefineSensor s;
  s.id = 3;
  s.map = noiselessLocalMap(w, sensor);
  s.pose = {sensor.x - 0.12, sensor.y + 0.1, sensor.yaw - deg2rad(3.0)};  // the filter's error
  s.range = 8.0;
  // The default (sensors fitted to the refined path) and the joint last stage.
  for (int joint_rounds : {0, 2}) {
    SCOPED_TRACE(joint_rounds);
    JointRefineParams p;
    p.joint_rounds = joint_rounds;
    const JointRefineResult r = refineJointly(kfs, {s}, p);
    ASSERT_TRUE(r.ok) << r.message;
    ASSERT_EQ(r.keyframes.size(), 2u);
    EXPECT_DOUBLE_EQ(r.keyframes[0].x, kf0.x);  // the gauge
    // Noiseless scans: what remains is the corners (measured 0.7 mm / 0.005 deg).
    const PoseError ek = poseError(r.keyframes[1], kf1);
    EXPECT_LT(ek.xy, 1.5e-3);
    EXPECT_LT(rad2deg(ek.yaw), 0.02);
    ASSERT_EQ(r.sensors.size(), 1u);
    EXPECT_TRUE(r.sensors[0].refined);
    EXPECT_TRUE(r.sensors[0].observable);
    // From 0.16 m / 3 deg off (measured 0.5-1.1 mm / 0.002-0.01 deg).
    const PoseError es = poseError(r.sensors[0].pose, sensor);
    EXPECT_LT(es.xy, 2e-3) << r.message;
    EXPECT_LT(rad2deg(es.yaw), 0.02);
    EXPECT_GT(r.sensors[0].residuals, 100u);
    EXPECT_LT(r.sensors[0].weak_std_xy, 0.01);
  }
}

TEST(JointRefinement, TheMatchCounterCountsAsTheFitDid) {
  World2D w;
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  const Pose2 sensor{7.0, 2.0, 3.0};
  std::vector<RefineKeyframe> kfs{keyframe(w, {3.0, 2.0, 0.1}, 0.0),
                                  keyframe(w, {3.8, 2.6, 0.45}, 1.0)};
  RefineSensor s;
  s.map = noiselessLocalMap(w, sensor);
  s.pose = {6.9, 2.05, 3.0};
  s.range = 8.0;
  JointRefineParams p;
  p.refine_path = false;  // the counter's keyframes are where the fit's were
  const KeyframeTargets targets(kfs, p);
  const RefinedSensor fit = refineJointly(kfs, {s}, p, &targets).sensors.at(0);
  ASSERT_TRUE(fit.refined);
  const SensorMatchCounter counter(kfs, s, targets, p);
  const SensorMatchCount n = counter.at(fit.pose);
  EXPECT_EQ(n.residuals, fit.residuals);
  EXPECT_EQ(n.conflicts, fit.conflicts);
  EXPECT_GT(n.residuals, 100u);
  // 0.3 m off: fewer points correspond (the finest gate is 5 cm; measured 247 of 479 net).
  const SensorMatchCount off = counter.at({fit.pose.x + 0.3, fit.pose.y, fit.pose.yaw});
  EXPECT_LT(off.net(), 0.6 * n.net());
  // No local map: nothing; other keyframes than the targets': refused.
  RefineSensor blind = s;
  blind.map = nullptr;
  EXPECT_EQ(SensorMatchCounter(kfs, blind, targets, p).at(fit.pose).residuals, 0u);
  std::vector<RefineKeyframe> other = kfs;
  other.pop_back();
  EXPECT_THROW(SensorMatchCounter(other, s, targets, p), std::invalid_argument);
}

TEST(JointRefinement, TheSameWithTheKeyframesTargetsGivenAndOthersRefused) {
  World2D w;
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  const Pose2 kf1{3.8, 2.6, 0.45};
  std::vector<RefineKeyframe> kfs{keyframe(w, {3.0, 2.0, 0.1}, 0.0), keyframe(w, kf1, 1.0)};
  kfs[1].pose = {kf1.x + 0.08, kf1.y - 0.06, kf1.yaw + deg2rad(2.0)};
  RefineSensor s;
  s.map = noiselessLocalMap(w, {7.0, 2.0, 3.0});
  s.pose = {6.88, 2.1, 3.0 - deg2rad(3.0)};
  s.range = 8.0;
  const JointRefineParams p;
  const KeyframeTargets targets(kfs, p);
  const JointRefineResult a = refineJointly(kfs, {s}, p), b = refineJointly(kfs, {s}, p, &targets);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_EQ(a.keyframes[1].x, b.keyframes[1].x);
  EXPECT_EQ(a.keyframes[1].yaw, b.keyframes[1].yaw);
  EXPECT_EQ(a.sensors[0].pose.x, b.sensors[0].pose.x);
  EXPECT_EQ(a.sensors[0].pose.yaw, b.sensors[0].pose.yaw);
  const JointRefineResult c = refineJointRounds(kfs, {s}, p, {}, {}, &targets);
  ASSERT_TRUE(c.ok);
  EXPECT_EQ(c.sensors[0].pose.x, refineJointRounds(kfs, {s}, p, {}, {}).sensors[0].pose.x);
  // Targets of other scans, or built with other target parameters, are refused by name.
  std::vector<RefineKeyframe> other = kfs;
  other[0].scan.pop_back();
  const KeyframeTargets others(other, p);
  EXPECT_THROW(refineJointly(kfs, {s}, p, &others), std::invalid_argument);
  JointRefineParams q = p;
  q.points_per_scan = 45;
  try {
    refineJointly(kfs, {s}, q, &targets);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()),
              "refineJointly: the keyframe targets given were built with other points_per_scan, "
              "sensor_points_per_scan, normal_radius or max_line_rms");
  }
}

TEST(JointRefinement, AWrongModeIsInconsistentNotConverged) {
  // The sensor's filter settled 2 m and 90 deg off (a wrong mode): the refinement can only move
  // it locally, and the robot's returns then fall where the sensor saw free space.
  World2D w;
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  const Pose2 sensor{7.0, 2.0, 3.0};
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 6; ++k)
    kfs.push_back(keyframe(w, {2.5 + 0.4 * k, 2.0 + 0.1 * k, 0.1 * k}, k));
  RefineSensor s;
  s.map = noiselessLocalMap(w, sensor);
  s.range = 8.0;
  s.pose = sensor;
  const JointRefineResult good = refineJointly(kfs, {s});
  ASSERT_TRUE(good.sensors[0].refined);
  EXPECT_TRUE(good.sensors[0].consistent) << good.sensors[0].conflictRatio();
  EXPECT_LT(good.sensors[0].conflictRatio(), 0.05);
  s.pose = {sensor.x - 2.0, sensor.y + 0.5, sensor.yaw + kPi / 2};
  const JointRefineResult bad = refineJointly(kfs, {s});
  EXPECT_GT(poseError(bad.sensors[0].pose, sensor).xy, 0.5);  // still wrong
  EXPECT_FALSE(bad.sensors[0].consistent) << bad.sensors[0].conflictRatio();
}

TEST(JointRefinement, CorridorSensorIsUnobservableAlongTheCorridor) {
  World2D w;  // 40 m of plain corridor, 2 m wide, along x
  w.addSegment({-20, 0}, {20, 0});
  w.addSegment({-20, 2}, {20, 2});
  const Pose2 sensor{0.0, 0.3, kPi / 2};
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 8; ++k) kfs.push_back(keyframe(w, {-2.0 + 0.5 * k, 1.0, 0.0}, k));
  RefineSensor s;
  s.map = noiselessLocalMap(w, sensor);
  s.pose = {sensor.x + 0.3, sensor.y + 0.03, sensor.yaw};
  s.range = 5.0;
  const JointRefineResult r = refineJointly(kfs, {s});
  ASSERT_TRUE(r.ok) << r.message;
  const RefinedSensor& o = r.sensors[0];
  ASSERT_TRUE(o.refined);
  EXPECT_FALSE(o.observable);
  // The weak direction is the corridor's axis (x, 0 deg); across it the sensor is pulled back.
  EXPECT_LT(std::min(o.weak_direction, kPi - o.weak_direction), deg2rad(5.0));
  EXPECT_NEAR(o.pose.y, sensor.y, 5e-3);
  EXPECT_GT(o.weak_std_xy, 0.05);
}

TEST(JointRefinement, TheRobotsBodyMakesTheCorridorSensorObservable) {
  World2D w;  // the corridor above, and the sensor sees the robot pass at every keyframe
  w.addSegment({-20, 0}, {20, 0});
  w.addSegment({-20, 2}, {20, 2});
  const Pose2 sensor{0.0, 0.3, kPi / 2};
  const RobotFootprint fp = RobotFootprint::pioneer3dx();
  std::vector<RefineKeyframe> kfs;
  RefineSensor s;
  for (int k = 0; k < 8; ++k) {
    const Pose2 robot{-2.0 + 0.5 * k, 1.0, 0.0};
    kfs.push_back(keyframe(w, robot, k));
    const std::vector<Segment> body = synthetic::robotBody(robot, fp);
    const LaserScan2D scan = simulateScan(w, sensor, noiseless(synthetic::fixedSensorSpec()),
                                          nullptr, k, nullptr, &body);
    RefineSensor::Detection d;
    d.keyframe = static_cast<size_t>(k);
    d.velocity = {0.5, 0.0, 0.0};
    for (const Point2& q : scanToPoints(scan)) {  // the returns on the body
      const Point2 u = robot.inverse().compose(sensor).transform(q);
      if (std::abs(fp.edgeDistance(u.x, u.y)) < 1e-6) d.points.push_back(q);
    }
    ASSERT_GE(d.points.size(), 10u) << "keyframe " << k;
    s.detections.push_back(d);
  }
  s.map = noiselessLocalMap(w, sensor);
  s.pose = {sensor.x + 0.3, sensor.y + 0.03, sensor.yaw};
  s.range = 5.0;
  const JointRefineResult r = refineJointly(kfs, {s});
  ASSERT_TRUE(r.ok) << r.message;
  const RefinedSensor& o = r.sensors[0];
  ASSERT_TRUE(o.refined);
  EXPECT_TRUE(o.observable) << "weakest std " << o.weak_std_xy;
  EXPECT_EQ(o.detections, 8u);
  EXPECT_NEAR(o.pose.x, sensor.x, 5e-3);
  EXPECT_NEAR(o.pose.y, sensor.y, 5e-3);
  EXPECT_NEAR(o.pose.yaw, sensor.yaw, deg2rad(0.1));
  // One pass at one speed cannot tell a clock offset from a shift along the corridor: the
  // offset stays at its prior (0) and the weakest direction, the corridor's, carries it.
  EXPECT_NEAR(o.clock_offset, 0.0, 0.01);
  EXPECT_LT(std::min(o.weak_direction, kPi - o.weak_direction), deg2rad(5.0));
}

TEST(JointRefinement, TheTwoFacesOfAThinWallAreNotMatched) {
  // A sensor inside a room sees the inside of its 0.1 m front wall; the robot in the corridor
  // sees its outside. Matched together they pull the sensor 0.1 m towards the corridor.
  World2D w;
  w.addSegment({-6, 0}, {6, 0});  // the corridor's far wall
  for (const double s : {-1.0, 1.0}) {
    w.addSegment({s * 0.45, 2.0}, {s * 6.0, 2.0});  // the front wall's outside, door at |x| < 0.45
    w.addSegment({s * 0.45, 2.1}, {s * 2.0, 2.1});  // ... its inside
    w.addSegment({s * 0.45, 2.0}, {s * 0.45, 2.1});  // the door's jambs
    w.addSegment({s * 2.0, 2.1}, {s * 2.0, 4.7});    // the room's side walls
  }
  w.addSegment({-2.0, 4.7}, {2.0, 4.7});
  const Pose2 sensor{0.3, 4.3, -kPi / 2 + 0.2};
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 13; ++k) kfs.push_back(keyframe(w, {-3.0 + 0.5 * k, 1.0, 0.0}, k));
  RefineSensor s;
  s.map = noiselessLocalMap(w, sensor);
  s.pose = {sensor.x + 0.04, sensor.y - 0.05, sensor.yaw + deg2rad(1.0)};
  s.range = 6.0;
  const JointRefineResult r = refineJointly(kfs, {s});
  ASSERT_TRUE(r.ok) << r.message;
  ASSERT_TRUE(r.sensors[0].refined);
  const PoseError e = poseError(r.sensors[0].pose, sensor);
  EXPECT_LT(e.xy, 0.01);
  EXPECT_LT(rad2deg(e.yaw), 0.2);
}

TEST(JointRefinement, PeopleTheSensorAlsoSawAreNoConflict) {
  // People walk where the sensor saw the floor free; the robot sees them there too. Those
  // returns say nothing against the sensor's pose (measured on random buildings: right room
  // and sparse sensors with 27-40 % "conflicts", all on people). Free space that the sensor
  // never saw occupied still counts: a wrong pose stays inconsistent.
  World2D w;
  w.addPolyline({{0, 0}, {8, 0}, {8, 5}, {0, 5}}, true);
  const Pose2 sensor{4.0, 4.7, -kPi / 2};
  const Point2 a{1.5, 2.5}, b{6.5, 2.5};
  constexpr int kScans = 60;
  LocalMapBuilder builder{LocalMapBuilderParams{}};
  for (int k = 0; k < kScans; ++k) {
    const std::vector<Circle> person{synthetic::walkingPerson(a, b, k, kScans)};
    builder.insertScan(simulateScan(w, sensor, noiseless(synthetic::fixedSensorSpec()), nullptr,
                                    0.1 * k, &person));
  }
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 7; ++k) {
    const Pose2 robot{1.5 + 0.8 * k, 3.8, 0.0};
    const std::vector<Circle> person{synthetic::walkingPerson(a, b, 3 * k + 1, 21)};
    RefineKeyframe f = keyframe(w, robot, k);
    f.scan = scanToPoints(
        simulateScan(w, robot, noiseless(synthetic::robotLaserSpec()), nullptr, k, &person));
    kfs.push_back(f);
  }
  RefineSensor s;
  s.map = builder.build();
  s.pose = sensor;
  s.range = 6.0;
  const JointRefineResult r = refineJointly(kfs, {s});
  ASSERT_TRUE(r.sensors[0].refined);
  EXPECT_LE(r.sensors[0].conflicts, 3u) << "of " << r.sensors[0].residuals;
  EXPECT_TRUE(r.sensors[0].consistent);
  s.pose = {sensor.x + 1.5, sensor.y - 2.0, sensor.yaw + kPi / 2};
  const JointRefineResult bad = refineJointly(kfs, {s});
  EXPECT_FALSE(bad.sensors[0].consistent) << bad.sensors[0].conflictRatio();
}

TEST(JointRefinement, WrongLoopClosureIsRejected) {
  // Two rooms 20 m apart. The robot drives in room A, then in room B; the RBPF's path (initial
  // values) wrongly puts room B's keyframes on top of room A's. Their scans do not overlap, so the
  // loop candidates must be rejected and the odometry must keep B where it is.
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  w.addBox(2.0, 2.5, 0.6, 0.6, 0.4);
  w.addPolyline({{19.5, -0.5}, {24, 0.8}, {23, 6.5}, {20.3, 5.5}}, true);  // no wall as in A
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 20; ++k) kfs.push_back(keyframe(w, {1.0 + 0.2 * k, 1.0, 0.0}, k));
  std::vector<Pose2> truth;
  for (int k = 0; k < 20; ++k) {
    const Pose2 t{21.0 + 0.05 * k, 1.0 + 0.2 * k, kPi / 2};
    kfs.push_back(keyframe(w, t, 20 + k));
    truth.push_back(t);
  }
  // The "wrong" initial values of room B: shifted onto room A, keeping the true odometry.
  for (int k = 20; k < 40; ++k)
    kfs[k].pose = {kfs[k].pose.x - 19.0, kfs[k].pose.y, kfs[k].pose.yaw};
  const JointRefineResult r = refineJointly(kfs, {});
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.rejected_pairs, 0u);  // room B's candidates, in every round
  EXPECT_GE(r.loop_pairs, 1u);      // room A's own loop (keyframes 15 apart) is kept
  // Nothing holds room B on top of room A: the odometry brings it back where it truly is. Its
  // one step from A to B (19 m, so its yaw std-dev is about 60 deg) pins where B is, not how B
  // is turned; B's own scans fix its shape.
  EXPECT_LT(poseError(r.keyframes[20], truth[0]).xy, 0.1);
  for (int k = 21; k < 40; ++k) {
    const PoseError e = poseError(r.keyframes[20].inverse().compose(r.keyframes[k]),
                                  truth[0].inverse().compose(truth[k - 20]));
    EXPECT_LT(e.xy, 0.01) << k;
    EXPECT_GT(std::hypot(r.keyframes[k].x - 3.0, r.keyframes[k].y - 2.0), 15.0) << k;
  }
  // Without the overlap check room B's wrong candidates are kept as loop pairs. (They used to
  // pull B 0.037 m off; with B's turn this loose, where B ends is no measure of it.)
  JointRefineParams no_check;
  no_check.min_pair_overlap = 0.0;
  const JointRefineResult bad = refineJointly(kfs, {}, no_check);
  EXPECT_EQ(bad.rejected_pairs, 0u);
  EXPECT_GT(bad.loop_pairs, r.loop_pairs);
}

TEST(JointRefinement, LongerSequentialLinksSpanStraightStretchesNotTurns) {
  // A corridor with a few boxes, 30 keyframes 0.25 m apart along it, then 6 turning in place by
  // 20 deg each at its end. Each keyframe is matched with the previous ones at offsets 1, 2, 4
  // and 8 (all within pair_distance), but a longer link (4, 8) only over less than
  // sequential_max_turn (30 deg) of turning. (The turning keyframes also get loop pairs, with
  // keyframes 15 and more back: counted apart.)
  World2D w;
  w.addSegment({-2, -1}, {12, -1});
  w.addSegment({-2, 1.5}, {12, 1.5});
  w.addBox(2.0, -0.8, 0.4, 0.3, 0.0);
  w.addBox(6.0, 1.3, 0.5, 0.3, 0.0);
  w.addBox(9.0, -0.8, 0.3, 0.3, 0.0);
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 30; ++k) kfs.push_back(keyframe(w, {0.25 * k, 0.0, 0.0}, k));
  for (int k = 1; k <= 6; ++k) kfs.push_back(keyframe(w, {7.25, 0.0, deg2rad(20.0 * k)}, 29 + k));
  const auto pairs = [&kfs](int sequential, double max_turn_deg) {
    JointRefineParams p;
    p.sequential_pairs = sequential;
    p.sequential_max_turn = deg2rad(max_turn_deg);
    const JointRefineResult r = refineJointly(kfs, {}, p);
    EXPECT_TRUE(r.ok) << r.message;
    EXPECT_EQ(r.rejected_pairs, 0u);
    return r.scan_pairs - r.loop_pairs;
  };
  // Straight: 29 + 28 (offsets 1, 2) + 26 + 22 (4, 8); the turn: 6 + 6, and only its first
  // keyframe (20 deg from the straight) linked 4 and 8 back.
  EXPECT_EQ(pairs(2, 30.0), 29u + 28u + 12u);
  EXPECT_EQ(pairs(4, 30.0), 29u + 28u + 26u + 22u + 12u + 2u);
  EXPECT_EQ(pairs(4, 360.0), 29u + 28u + 26u + 22u + 12u + 12u);
}

TEST(JointRefinement, NeighboursFarApartByTheOdometryAreOverlapChecked) {
  // Two keyframes, one in each of two rooms 20 m apart (a gap in the recording), the second's
  // initial pose wrongly on top of the first. Their scans share nothing: a pair 19 m apart by
  // the odometry is checked for overlap like a loop and dropped; 0.3 m apart it is kept
  // unchecked (neighbours may legitimately see little in common).
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  w.addBox(2.0, 2.5, 0.6, 0.6, 0.4);
  w.addPolyline({{19.5, -0.5}, {24, 0.8}, {23, 6.5}, {20.3, 5.5}}, true);
  std::vector<RefineKeyframe> kfs{keyframe(w, {1.0, 1.0, 0.0}, 0.0),
                                  keyframe(w, {21.0, 1.0, kPi / 2}, 1.0)};
  kfs[1].pose = {2.0, 1.0, kPi / 2};
  JointRefineParams p;
  p.loop.enabled = false;
  EXPECT_EQ(refineJointly(kfs, {}, p).scan_pairs, 0u);
  JointRefineParams no_check = p;
  no_check.min_pair_overlap = 0.0;
  EXPECT_EQ(refineJointly(kfs, {}, no_check).scan_pairs, 1u);
  kfs[1].odom = {1.3, 1.0, kPi / 2};  // the same scans, 0.3 m apart by the odometry
  EXPECT_EQ(refineJointly(kfs, {}, p).scan_pairs, 1u);
}

TEST(JointRefinement, KeyframeAfterALeftOutLapHasLooseOdometry) {
  // The companion keeps two keyframes per place: a third pass adds none, and the next keyframe
  // it keeps is joined to the previous one by the odometry of the whole lap in between (here
  // 0.3 m and 4 deg of drift). With that travel its odometry factor is loose and the scans place
  // it; taken as a 0.6 m step it would be pulled towards the drifted odometry.
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  w.addBox(2.0, 2.5, 0.6, 0.6, 0.4);
  std::vector<RefineKeyframe> kfs;
  for (int k = 0; k < 10; ++k) kfs.push_back(keyframe(w, {1.0 + 0.3 * k, 1.2, 0.05 * k}, k));
  const Pose2 truth{2.5, 1.6, 0.3};
  RefineKeyframe back = keyframe(w, truth, 100.0);
  back.odom = kfs.back().odom.compose(kfs.back().pose.inverse().compose(truth))
                  .compose({0.3, 0.0, deg2rad(4.0)});  // the lap's drift
  kfs.push_back(back);
  // The odometry's robust loss (odom_huber) would let the scans win here too: the factor's
  // looseness alone is checked.
  JointRefineParams quadratic;
  quadratic.odom_huber = 0.0;
  double err[2];
  for (int travel = 0; travel < 2; ++travel) {
    kfs.back().travelled = travel ? 30.0 : 0.0;
    kfs.back().turned = travel ? 2.0 * kPi : 0.0;
    const JointRefineResult r = refineJointly(kfs, {}, quadratic);
    ASSERT_TRUE(r.ok) << r.message;
    err[travel] = poseError(r.keyframes.back(), truth).xy;
  }
  // Measured 0.1 mm with the travel, 2.1 mm without (the scans' robust loss holds the rest).
  EXPECT_LT(err[1], 5e-4);
  EXPECT_GT(err[0], 1e-3);
}

TEST(JointRefinement, WheelsCountingAReversalForwardsYieldToTheScans) {
  // The robot drives 2.7 m along a room, then backs up 0.8 m; its wheels count the reversal
  // forwards (freiburg-079's do, for 25 scans). The initial poses are right (the SLAM's scan
  // matching followed the reversal). With the odometry's Huber loss the scans keep the
  // backing-up keyframes there; with a quadratic one each is split between them and the wheels.
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  w.addBox(2.0, 2.5, 0.6, 0.6, 0.4);
  w.addBox(4.5, 1.0, 0.4, 0.8, 0.0);
  std::vector<RefineKeyframe> kfs;
  std::vector<Pose2> truth;
  for (int k = 0; k < 10; ++k) truth.push_back({1.0 + 0.3 * k, 2.0, 0.02 * k});
  for (int k = 1; k <= 4; ++k) truth.push_back(truth[9].compose({-0.2 * k, 0.0, 0.0}));
  for (size_t k = 0; k < truth.size(); ++k) kfs.push_back(keyframe(w, truth[k], k));
  for (size_t k = 10; k < kfs.size(); ++k)  // forwards, by as much
    kfs[k].odom = kfs[k - 1].odom.compose({0.2, 0.0, 0.0});
  JointRefineParams quadratic;
  quadratic.odom_huber = 0.0;
  double worst[2] = {0.0, 0.0};
  for (int robust = 0; robust < 2; ++robust) {
    const JointRefineResult r = refineJointly(kfs, {}, robust ? JointRefineParams{} : quadratic);
    ASSERT_TRUE(r.ok) << r.message;
    for (size_t k = 0; k < truth.size(); ++k)
      worst[robust] = std::max(worst[robust], poseError(r.keyframes[k], truth[k]).xy);
  }
  // Measured: 5 mm with the Huber loss (at its default 5; 3 mm at 3), 0.45 m without.
  EXPECT_LT(worst[1], 0.01);
  EXPECT_GT(worst[0], 0.1);
}

TEST(JointRefinement, TheOdometrysSystematicErrorsAreEstimatedWithThePath) {
  // A loop around a room with a box, driven forward and turning at the corners. The wheels read
  // every metre 3 % long and turn the heading 1 deg per metre (a wheel radius and a wheel-radius
  // mismatch off), the turns 4 % short (the wheelbase): no noise. The scans place every keyframe;
  // the odometry between them is the biased reading, which the joint problem explains.
  World2D w;
  w.addPolyline({{-1, -1}, {9, -1}, {9, 6}, {-1, 6}}, true);
  w.addBox(4.0, 2.5, 1.2, 0.8, 0.3);
  w.addCircle({7.5, 4.5}, 0.2);
  std::vector<Pose2> truth;
  for (int k = 0; k < 28; ++k) truth.push_back({0.3 * k, 0.0, 0.0});
  for (int k = 0; k <= 6; ++k) truth.push_back({8.1, 0.0, k * kPi / 12});  // turning in place
  for (int k = 1; k < 17; ++k) truth.push_back({8.1, 0.3 * k, kPi / 2});
  for (int k = 1; k <= 6; ++k) truth.push_back({8.1, 4.8, kPi / 2 + k * kPi / 12});
  for (int k = 1; k < 24; ++k) truth.push_back({8.1 - 0.3 * k, 4.8, kPi});
  const double scale = 0.03, drift = deg2rad(1.0), rot = -0.04;
  std::vector<RefineKeyframe> kfs;
  Pose2 odom{0, 0, 0};
  for (size_t k = 0; k < truth.size(); ++k) {
    if (k) {  // the reading of the true step
      const Pose2 rel = truth[k - 1].inverse().compose(truth[k]);
      const double d = std::hypot(rel.x, rel.y);
      const double yaw = rel.yaw * (1 + rot) + drift * d;
      odom = odom.compose({d * (1 + scale) * std::cos(0.5 * yaw),
                           d * (1 + scale) * std::sin(0.5 * yaw), yaw});
    }
    kfs.push_back(keyframe(w, truth[k], static_cast<double>(k)));
    kfs.back().odom = odom;
    // The RBPF's path: near the truth, a little off.
    kfs.back().pose = {truth[k].x + 0.01 * std::sin(1.3 * k), truth[k].y + 0.01 * std::cos(0.7 * k),
                       truth[k].yaw + deg2rad(0.3) * std::sin(0.9 * k)};
  }
  kfs[0].pose = truth[0];
  const JointRefineParams all;  // the defaults estimate all three
  const JointRefineResult r = refineJointly(kfs, {}, all);
  ASSERT_TRUE(r.ok) << r.message;
  ASSERT_TRUE(r.odometry.estimated);
  // Measured: 2.96 %, 0.97 deg/m, -3.7 %; every keyframe within 1.9 mm (4.6 mm uncalibrated).
  EXPECT_NEAR(r.odometry.scale_error, scale, 0.002);
  EXPECT_NEAR(rad2deg(r.odometry.drift), 1.0, 0.1);
  EXPECT_NEAR(r.odometry.rotation_scale_error, rot, 0.01);
  EXPECT_GT(r.odometry.scale_error_std, 0.0);
  EXPECT_LT(r.odometry.scale_error_std, 0.01);
  const auto worst = [&truth](const JointRefineResult& x) {
    double w = 0;
    for (size_t k = 0; k < truth.size(); ++k)
      w = std::max(w, poseError(x.keyframes[k], truth[k]).xy);
    return w;
  };
  EXPECT_LT(worst(r), 5e-3);
  // The scale held (the paper profile): the drift and the turns are still found.
  JointRefineParams no_scale;
  no_scale.odom_scale_std = 0.0;
  const JointRefineResult d = refineJointly(kfs, {}, no_scale);
  ASSERT_TRUE(d.odometry.estimated);
  EXPECT_EQ(d.odometry.scale_error, 0.0);
  EXPECT_EQ(d.odometry.scale_error_std, 0.0);
  EXPECT_NEAR(rad2deg(d.odometry.drift), 1.0, 0.15);
  EXPECT_NEAR(d.odometry.rotation_scale_error, rot, 0.01);
  // Off, or on a path too short to tell: held at zero, the plain motion model.
  JointRefineParams off = all;
  off.odom_calibration = false;
  const JointRefineResult o = refineJointly(kfs, {}, off);
  EXPECT_FALSE(o.odometry.estimated);
  EXPECT_EQ(o.odometry.drift, 0.0);
  // Measured 4.6 mm against 1.9 mm (29 mm against 2.9 mm when each keyframe was matched with its
  // two neighbours only: the longer sequential links hold much of the path on their own).
  EXPECT_GT(worst(o), 2.0 * worst(r));
  // The joint rounds (where the sensors move the path too) continue this problem: from the
  // refined path and its calibration, two rounds (here without sensors) keep both. Without the
  // calibration in them, as before refineJointRounds, the rounds bend the path towards the
  // biased odometry (measured: 2.07 mm before the rounds, 2.09 mm after; 4.6 mm without the
  // calibration).
  JointRefineParams rounds = all;
  rounds.joint_rounds = 2;
  std::vector<RefineKeyframe> refined = kfs;
  for (size_t k = 0; k < kfs.size(); ++k) refined[k].pose = r.keyframes[k];
  const JointRefineResult j = refineJointRounds(refined, {}, rounds, r.closures, r.odometry);
  ASSERT_TRUE(j.ok) << j.message;
  ASSERT_TRUE(j.odometry.estimated);
  EXPECT_NEAR(j.odometry.scale_error, scale, 0.002);
  EXPECT_NEAR(rad2deg(j.odometry.drift), 1.0, 0.1);
  EXPECT_LT(worst(j), 1.2 * worst(r));
  rounds.odom_calibration = false;
  const JointRefineResult u = refineJointRounds(refined, {}, rounds, r.closures, r.odometry);
  ASSERT_TRUE(u.ok);
  EXPECT_GT(worst(u), 1.5 * worst(j));
  const std::vector<RefineKeyframe> few(kfs.begin(), kfs.begin() + 20);  // 5.7 m
  const JointRefineResult s = refineJointly(few, {}, all);
  ASSERT_TRUE(s.ok);
  EXPECT_FALSE(s.odometry.estimated);
  EXPECT_EQ(s.odometry.scale_error, 0.0);
  // The threads (default: one per core) do not change the solution: the loop search's and the
  // pairs' correspondences are each their own; Ceres adds its threads' partial costs in the
  // order they come, which can move the last bits (allowed here: a nanometre).
  for (int threads : {1, 3}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    JointRefineParams t = all;
    t.threads = t.loop.threads = threads;
    const JointRefineResult x = refineJointly(kfs, {}, t);
    ASSERT_TRUE(x.ok) << x.message;
    ASSERT_EQ(x.keyframes.size(), r.keyframes.size());
    for (size_t k = 0; k < kfs.size(); ++k) {
      EXPECT_NEAR(x.keyframes[k].x, r.keyframes[k].x, 1e-9) << k;
      EXPECT_NEAR(x.keyframes[k].y, r.keyframes[k].y, 1e-9) << k;
      EXPECT_NEAR(x.keyframes[k].yaw, r.keyframes[k].yaw, 1e-9) << k;
    }
    EXPECT_NEAR(x.odometry.drift, r.odometry.drift, 1e-9);
    EXPECT_EQ(x.scan_pairs, r.scan_pairs);
  }
}

TEST(JointRefinement, MapSpreadGrowsWhenAKeyframeIsMisplaced) {
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  std::vector<RefineKeyframe> kfs;
  std::vector<Pose2> poses;
  for (int k = 0; k < 8; ++k) {
    kfs.push_back(keyframe(w, {1.0 + 0.5 * k, 2.0, 0.2 * k}, k));
    poses.push_back(kfs.back().pose);
  }
  const double right = mapSpread(kfs, poses);
  EXPECT_GT(right, 0.0);
  EXPECT_LT(right, 0.5);  // eight views of the same four walls
  poses[4] = {poses[4].x + 0.3, poses[4].y - 0.2, poses[4].yaw + 0.05};
  EXPECT_GT(mapSpread(kfs, poses), right * 1.05);  // its walls drawn a second time
  EXPECT_EQ(mapSpread({}, {}), 0.0);
}

TEST(JointRefinement, MapSpreadIsTheSameOnAnyThreadsAndAnyFloorSize) {
  World2D w;
  w.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
  w.addBox(2.45, 1.6, 0.5, 0.6);
  std::vector<RefineKeyframe> kfs;
  std::vector<Pose2> poses;
  for (int k = 0; k < 6; ++k) {
    kfs.push_back(keyframe(w, {1.1 + 0.7 * k, 2.3, 0.3 * k}, k));
    poses.push_back(kfs.back().pose);
  }
  const double one = mapSpread(kfs, poses, 0.05, 10.0, 1);
  EXPECT_EQ(mapSpread(kfs, poses, 0.05, 10.0, 3), one);
  // The same views again 2048 m away (a whole number of cells): twice the points on twice the
  // cells, the same spread. The box around both is too large for a bitmap of its cells (the
  // cells' keys are sorted instead): both ways count the same.
  std::vector<RefineKeyframe> twice = kfs;
  std::vector<Pose2> far = poses;
  for (size_t k = 0; k < kfs.size(); ++k) {
    twice.push_back(kfs[k]);
    far.push_back({poses[k].x + 2048.0, poses[k].y + 2048.0, poses[k].yaw});
  }
  EXPECT_NEAR(mapSpread(twice, far, 0.05, 10.0, 2), one, 1e-12);
  // A keyframe at a non-finite pose draws nothing (its points are left out, not counted).
  std::vector<Pose2> bad = poses;
  bad.push_back({std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0});
  std::vector<RefineKeyframe> more = kfs;
  more.push_back(kfs[0]);
  EXPECT_EQ(mapSpread(more, bad, 0.05, 10.0, 2), one);
}

TEST(JointRefinement, ThePathKeptIsTheOneThatSpreadsTheMapLeast) {
  // The spreads measured on edmonton (SLAM, graph, refined from the graph): the graph's.
  EXPECT_EQ(choosePath(0.7684, 0.7549, 0.7758, 0.01), PathChoice::kLoopGraph);
  // A refinement that tightens the graph's map, or spreads it within the margin: refined.
  EXPECT_EQ(choosePath(0.398, 0.30, 0.238, 0.01), PathChoice::kRefined);
  EXPECT_EQ(choosePath(0.60, 0.55, 0.555, 0.01), PathChoice::kRefined);
  // ... but not within the margin over the SLAM's when the graph is worse than both.
  EXPECT_EQ(choosePath(0.60, 0.70, 0.62, 0.01), PathChoice::kSlam);
  // No graph (it closed nothing the path missed): refined against the SLAM's only.
  EXPECT_EQ(choosePath(0.7304, 0.0, 0.7350, 0.01), PathChoice::kRefined);
  EXPECT_EQ(choosePath(0.7304, 0.0, 0.7688, 0.01), PathChoice::kSlam);
}

TEST(JointRefinement, TooFewKeyframesIsANamedNoOp) {
  const JointRefineResult r = refineJointly({RefineKeyframe{}}, {});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("fewer than two"), std::string::npos);
  EXPECT_EQ(r.keyframes.size(), 1u);
  // The joint rounds alone, likewise; and without correspondence gates.
  JointRefineParams rounds;
  rounds.joint_rounds = 2;
  const JointRefineResult j = refineJointRounds({RefineKeyframe{}}, {}, rounds, {}, {});
  EXPECT_FALSE(j.ok);
  EXPECT_NE(j.message.find("fewer than two"), std::string::npos);
  EXPECT_EQ(j.keyframes.size(), 1u);
  rounds.gates.clear();
  const JointRefineResult g =
      refineJointRounds({RefineKeyframe{}, RefineKeyframe{}}, {}, rounds, {}, {});
  EXPECT_FALSE(g.ok);
  EXPECT_NE(g.message.find("no correspondence gates"), std::string::npos);
}

TEST(JointRefinement, InputNotFiniteOrASolveThatFailsIsANamedNoOp) {
  World2D w;
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  const Pose2 kf1{3.8, 2.6, 0.45};
  std::vector<RefineKeyframe> kfs{keyframe(w, {3.0, 2.0, 0.1}, 0.0), keyframe(w, kf1, 1.0)};
  kfs[1].pose = {kf1.x + 0.08, kf1.y - 0.06, kf1.yaw};
  RefineSensor s;
  s.id = 3;
  s.map = noiselessLocalMap(w, {7.0, 2.0, 3.0});
  s.pose = {6.9, 2.1, 3.0};
  s.range = 8.0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto expectNoOp = [&](const std::vector<RefineKeyframe>& k,
                              const std::vector<RefineSensor>& ss, const std::string& why) {
    const JointRefineResult r = refineJointly(k, ss);
    EXPECT_FALSE(r.ok);
    EXPECT_NE(r.message.find(why), std::string::npos) << r.message;
    ASSERT_EQ(r.keyframes.size(), k.size());
    for (size_t i = 0; i < k.size(); ++i)
      EXPECT_EQ(std::memcmp(&r.keyframes[i], &k[i].pose, sizeof(Pose2)), 0) << i;
    ASSERT_EQ(r.sensors.size(), ss.size());
    for (size_t i = 0; i < ss.size(); ++i)
      EXPECT_EQ(std::memcmp(&r.sensors[i].pose, &ss[i].pose, sizeof(Pose2)), 0) << i;
  };
  ASSERT_TRUE(refineJointly(kfs, {s}).ok);  // (the same problem, finite, is solved)
  std::vector<RefineKeyframe> bad = kfs;
  bad[1].pose.yaw = nan;
  expectNoOp(bad, {s}, "keyframe 1's pose is not finite");
  bad = kfs;
  bad[0].stamp = std::numeric_limits<double>::infinity();
  expectNoOp(bad, {s}, "keyframe 0's stamp is not finite");
  RefineSensor t = s;
  t.pose.x = nan;
  expectNoOp(kfs, {t}, "sensor 3's pose is not finite");
  t = s;
  t.clock_offset = nan;
  expectNoOp(kfs, {t}, "sensor 3's clock offset is not finite");
  // NaN points in the scans are left out, not refused.
  bad = kfs;
  bad[1].scan[7] = {nan, 1.0};
  EXPECT_TRUE(refineJointly(bad, {s}).ok);
  // Finite but absurd (a keyframe 1e200 m away): the residuals overflow and the solve fails.
  bad = kfs;
  bad[1].pose.x = 1e200;
  bad[1].odom.x = 1e200;
  expectNoOp(bad, {s}, "a solve failed");
  EXPECT_EQ(nonFiniteInput(kfs, {s}), "");
}

TEST(JointRefinement, TrajectoryCorrectionMovesEachSegmentWithItsKeyframe) {
  const std::vector<std::pair<double, Pose2>> traj{
      {0.0, {0, 0, 0}}, {0.5, {0.5, 0, 0}}, {1.0, {1, 0, 0}}, {1.5, {1.5, 0, 0}}};
  const std::vector<Pose2> before{{0, 0, 0}, {1, 0, 0}}, after{{0, 0, 0}, {1, 0.1, kPi / 2}};
  const auto out = correctTrajectory(traj, {0.0, 1.0}, before, after);
  ASSERT_EQ(out.size(), 4u);
  EXPECT_NEAR(out[1].second.x, 0.5, 1e-12);
  EXPECT_NEAR(out[2].second.y, 0.1, 1e-12);
  EXPECT_NEAR(out[3].second.x, 1.0, 1e-12);  // 0.5 ahead of keyframe 1, now along +y
  EXPECT_NEAR(out[3].second.y, 0.6, 1e-12);
  // Blended: half-way, half keyframe 0's (0.5, 0, 0) and half keyframe 1's (1, -0.4, 90 deg);
  // after the last keyframe, rigid with it.
  const auto bl = correctTrajectory(traj, {0.0, 1.0}, before, after, true);
  EXPECT_NEAR(bl[1].second.x, 0.75, 1e-12);
  EXPECT_NEAR(bl[1].second.y, -0.2, 1e-12);
  EXPECT_NEAR(bl[1].second.yaw, kPi / 4, 1e-12);
  EXPECT_NEAR(bl[3].second.y, 0.6, 1e-12);
}

TEST(JointRefinement, ASensorIsCarriedWithThePathAroundIt) {
  // Two keyframes near the sensor, both moved by the same rigid correction (0.4 m along y and
  // 5 deg about the origin); a third one far from it, moved otherwise, is not used.
  const Pose2 fix{0.0, 0.4, deg2rad(5.0)};
  const std::vector<Pose2> before{{1, 0, 0}, {2, 0, 0.3}, {40, 0, 0}};
  const std::vector<Pose2> after{fix.compose(before[0]), fix.compose(before[1]), {41, 3, 1}};
  const Pose2 sensor{2.5, 1.0, -1.0};
  const Pose2 c = carriedWithPath(sensor, 5.0, before, after);
  const Pose2 want = fix.compose(sensor);
  EXPECT_NEAR(c.x, want.x, 1e-12);
  EXPECT_NEAR(c.y, want.y, 1e-12);
  EXPECT_NEAR(c.yaw, want.yaw, 1e-12);
  // Keyframes moved apart: the mean of the two moves (0 and 0.2 m along x).
  const Pose2 m = carriedWithPath(sensor, 5.0, before,
                                  {before[0], {2.2, 0, 0.3}, before[2]});
  EXPECT_NEAR(m.x, 2.6, 1e-12);
  EXPECT_NEAR(m.y, 1.0, 1e-12);
  EXPECT_NEAR(m.yaw, -1.0, 1e-12);
  // None within range: the nearest keyframe's move; no keyframes: the pose itself.
  const Pose2 n = carriedWithPath(sensor, 0.5, before, after);
  EXPECT_NEAR(n.x, fix.compose(sensor).x, 1e-12);
  const Pose2 z = carriedWithPath(sensor, 5.0, {}, {});
  EXPECT_EQ(z.x, sensor.x);
  EXPECT_EQ(z.yaw, sensor.yaw);
}

/** A corridor along x, 2 m wide, with a door niche 1 m wide in its lower wall at x in [0.5, 1.5]
 * (\a niche false: plain), and 12 keyframes along its middle. */
World2D nicheCorridor(bool niche) {
  World2D w;
  w.addSegment({-20, 2}, {20, 2});
  if (!niche) {
    w.addSegment({-20, 0}, {20, 0});
    return w;
  }
  w.addSegment({-20, 0}, {0.5, 0});
  w.addPolyline({{0.5, 0}, {0.5, -0.4}, {1.5, -0.4}, {1.5, 0}}, false);
  w.addSegment({1.5, 0}, {20, 0});
  return w;
}

TEST(JointRefinement, RestartsAlongTheWeakestDirectionKeepTheFitThatExplainsMost) {
  // The sensor sees a stretch of corridor and a niche: its fit stops wherever it starts within
  // a few centimetres of the truth, with a covariance of half a millimetre (noiseless scans).
  const Pose2 sensor{1.0, 1.9, -kPi / 2};  // on the upper wall, facing the niche
  const auto score = [](const RefinedSensor& r) {
    return static_cast<double>(r.residuals) - static_cast<double>(r.conflicts);
  };
  for (const bool niche : {true, false}) {
    SCOPED_TRACE(niche);
    const World2D w = nicheCorridor(niche);
    std::vector<RefineKeyframe> kfs;
    for (int k = 0; k < 12; ++k) kfs.push_back(keyframe(w, {-2.0 + 0.5 * k, 1.0, 0.0}, k));
    RefineSensor s;
    s.map = noiselessLocalMap(w, sensor);
    s.range = 5.0;
    JointRefineParams p;
    const KeyframeTargets targets(kfs, p);
    int stalled = 0;
    for (const double off : {0.0, 0.12, -0.2}) {
      SCOPED_TRACE(off);
      s.pose = {sensor.x + off, sensor.y + 0.02, sensor.yaw};
      std::vector<RefinedSensor> fits = refineJointly(kfs, {s}, p, &targets).sensors;
      const RefinedSensor before = fits[0];
      ASSERT_TRUE(before.refined);
      EXPECT_LT(before.weak_std_xy, niche ? 1e-3 : 1e6);  // plain: unobservable anyway
      stalled += niche && std::abs(before.pose.x - sensor.x) > 0.03;
      p.restart_shift = 0.0;  // off: nothing changes
      std::vector<RefinedSensor> same = fits;
      restartAlongWeakest(kfs, {s}, p, targets, same);
      EXPECT_EQ(same[0].pose.x, before.pose.x);
      EXPECT_EQ(same[0].weak_std_xy, before.weak_std_xy);
      p.restart_shift = 0.15;
      restartAlongWeakest(kfs, {s}, p, targets, fits);
      const RefinedSensor& r = fits[0];
      EXPECT_GE(score(r), score(before));
      EXPECT_EQ(r.before.x, before.before.x);
      if (r.pose.x == before.pose.x) {  // kept: its covariance only widened
        EXPECT_GE(r.weak_std_xy, before.weak_std_xy);
      }
      EXPECT_NEAR(r.pose.y, sensor.y, 5e-3);  // across the corridor: pinned
      // Within 3 cm along it, or not observable: never converged farther (measured: from
      // 0.2 m off 0.886 -> 1.013; from 0.12 off the fit at 1.042 kept, its restarts 7 cm
      // apart: unobservable; from the truth 0.998, std 0.021).
      if (r.observable) {
        EXPECT_LT(std::abs(r.pose.x - sensor.x), 0.03) << r.pose.x;
      }
      if (!niche) {
        EXPECT_FALSE(r.observable);
      }
    }
    if (niche) {
      EXPECT_GE(stalled, 1);  // the case the restarts are for
    }
  }
  // Where every start comes back (walls none parallel to another): the same fit, observable.
  World2D w;
  w.addPolyline({{0, 0}, {9, 0.5}, {8, 4}, {4, 5}, {0.5, 4.5}}, true);
  std::vector<RefineKeyframe> kfs{keyframe(w, {3.0, 2.0, 0.1}, 0.0),
                                  keyframe(w, {3.8, 2.6, 0.45}, 1.0)};
  RefineSensor s;
  s.map = noiselessLocalMap(w, {7.0, 2.0, 3.0});
  s.pose = {6.9, 2.05, 3.0};
  s.range = 8.0;
  const JointRefineParams p;
  const KeyframeTargets targets(kfs, p);
  std::vector<RefinedSensor> fits = refineJointly(kfs, {s}, p, &targets).sensors;
  const RefinedSensor before = fits[0];
  restartAlongWeakest(kfs, {s}, p, targets, fits);
  EXPECT_TRUE(fits[0].observable);
  EXPECT_NEAR(fits[0].pose.x, before.pose.x, 1e-4);
  EXPECT_NEAR(fits[0].pose.y, before.pose.y, 1e-4);
  EXPECT_LT(fits[0].weak_std_xy, 1e-3);
}

}  // namespace
}  // namespace ispace_mapshare
