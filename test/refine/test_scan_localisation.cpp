// The poses between the refined keyframes (localiseScans): a scan whose odometry put it off is
// matched back to where it was taken; one that matches nothing keeps the odometry's pose; poses
// outside the keyframes' stretch and the keyframes themselves are left as correctTrajectory
// leaves them; the same on any number of threads and with the keyframes' targets given (built
// once for the refinement's stages); sizes, and targets of other scans or parameters, that
// disagree are named errors.
#include <gtest/gtest.h>

#include <limits>
#include <stdexcept>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/scan_localisation.h"

namespace ispace_mapshare {
namespace {

/** A noiseless robot scan at \a truth, with \a people. */
std::vector<Point2> scanAt(const World2D& w, const Pose2& truth,
                           const std::vector<Circle>& people = {}) {
  LaserSpec s = synthetic::robotLaserSpec();
  s.noise_sigma = 0.0;
  return scanToPoints(simulateScan(w, truth, s, nullptr, 0.0, &people));
}

/** Two keyframes in the L-shaped room and, between them, two scans whose SLAM poses (odometry
 * from the first keyframe) are off; the keyframes refined by a shift the trajectory follows. */
struct Scene {
  World2D w = synthetic::lShapedRoom();
  Pose2 a{2.0, 2.0, 0.1}, b{2.6, 2.2, 0.3};
  Pose2 s1{2.2, 2.05, 0.15}, s2{2.4, 2.15, 0.25};  // the truth between them
  Pose2 shift{0.05, -0.03, 0.02};                   // SLAM frame -> map frame of the keyframes
  std::vector<RefineKeyframe> kfs;
  std::vector<Pose2> before, after;
  std::vector<std::pair<double, Pose2>> traj;
  std::vector<TimedScan> scans;

  /** With \a person: someone 1.2 m ahead of the robot at the first keyframe, walking the same
   * way at a third of its pace (a few centimetres from one scan to the next, within the gates). */
  explicit Scene(bool person = false) {
    const auto people = [&](const Pose2& robot) {
      const Point2 c = a.transform({1.2, 0.0});
      return person ? std::vector<Circle>{{{c.x + (robot.x - a.x) / 3, c.y + (robot.y - a.y) / 3},
                                           0.3}}
                    : std::vector<Circle>{};
    };
    for (const auto& [t, p] : {std::pair<double, Pose2>{0.0, a}, {1.0, b}}) {
      RefineKeyframe k;
      k.stamp = t;
      k.scan = scanAt(w, p, people(p));
      kfs.push_back(k);
      after.push_back(p);
      before.push_back(shift.inverse().compose(p));  // where the SLAM had it
    }
    // The SLAM's poses of the scans: their truth in its frame, with odometry errors.
    // About twice the motion model's std-devs over the stretch (its floors, 1 cm and 0.5 deg).
    const Pose2 e1{0.02, -0.01, deg2rad(0.8)}, e2{-0.01, 0.02, deg2rad(-1.0)};
    traj = {{-0.5, shift.inverse().compose(Pose2{1.8, 1.95, 0.05})},
            {0.0, before[0]},
            {0.3, shift.inverse().compose(s1).compose(e1)},
            {0.6, shift.inverse().compose(s2).compose(e2)},
            {1.0, before[1]},
            {1.4, shift.inverse().compose(Pose2{2.9, 2.3, 0.35})}};
    for (const auto& [t, p] : traj) {
      (void)p;
      const Pose2 truth = t == 0.3 ? s1 : t == 0.6 ? s2 : t == 0.0 ? a : t == 1.0 ? b : Pose2{};
      scans.push_back(TimedScan::of(
          t, t == 0.3 || t == 0.6 ? scanAt(w, truth, people(truth)) : std::vector<Point2>{}, {}));
    }
  }
};

double yawErr(const Pose2& p, const Pose2& q) { return std::abs(wrapAngle(p.yaw - q.yaw)); }

TEST(ScanLocalisation, ScansBetweenKeyframesAreMatchedBackToTheirPoses) {
  const Scene sc;
  const auto moved = correctTrajectory(sc.traj, {0.0, 1.0}, sc.before, sc.after);
  // Moved rigidly with the keyframe, the odometry's errors stay: 2 cm, 0.8-1 deg.
  EXPECT_GT(std::hypot(moved[2].second.x - sc.s1.x, moved[2].second.y - sc.s1.y), 0.02);
  ScanLocalisationCounts n;
  const auto out = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, {}, &n);
  ASSERT_EQ(out.size(), sc.traj.size());
  EXPECT_EQ(n.between, 2u);
  EXPECT_EQ(n.localised, 2u);
  for (const auto& [i, truth] : {std::pair<size_t, Pose2>{2, sc.s1}, {3, sc.s2}}) {
    EXPECT_LT(std::hypot(out[i].second.x - truth.x, out[i].second.y - truth.y), 0.002) << i;
    EXPECT_LT(yawErr(out[i].second, truth), deg2rad(0.05)) << i;
  }
  // The keyframes and the poses outside their stretch: as correctTrajectory leaves them.
  for (const size_t i : {0u, 1u, 4u, 5u}) {
    EXPECT_DOUBLE_EQ(out[i].second.x, moved[i].second.x) << i;
    EXPECT_DOUBLE_EQ(out[i].second.yaw, moved[i].second.yaw) << i;
  }
}

TEST(ScanLocalisation, APersonWalkingWithTheRobotDoesNotDragTheScans) {
  // Matched to whichever keyframe's view of the person was nearer, the person's points dragged
  // the scans 3-4 cm and 0.3 deg (the first version); they are on no surface both keyframes saw.
  const Scene sc(true);
  ScanLocalisationCounts n;
  const auto out = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, {}, &n);
  EXPECT_EQ(n.localised, 2u);
  for (const auto& [i, truth] : {std::pair<size_t, Pose2>{2, sc.s1}, {3, sc.s2}}) {
    EXPECT_LT(std::hypot(out[i].second.x - truth.x, out[i].second.y - truth.y), 0.003) << i;
    EXPECT_LT(yawErr(out[i].second, truth), deg2rad(0.1)) << i;
  }
}

TEST(ScanLocalisation, AScanThatMatchesNothingKeepsTheOdometrysPose) {
  Scene sc;
  // Scan 0.3 is of another place (a corner of the room the keyframes do not see like this):
  // points 3 m away from anything the keyframes saw.
  for (std::array<float, 4>& q : sc.scans[2].sources) q[0] += 30.0f;
  ScanLocalisationCounts n;
  const auto out = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, {}, &n);
  const auto moved = correctTrajectory(sc.traj, {0.0, 1.0}, sc.before, sc.after);
  EXPECT_EQ(n.between, 2u);
  EXPECT_EQ(n.localised, 1u);
  EXPECT_DOUBLE_EQ(out[2].second.x, moved[2].second.x);
  EXPECT_DOUBLE_EQ(out[2].second.yaw, moved[2].second.yaw);
  // Without a scan at its stamp, a pose is not between-keyframe work at all.
  sc.scans.erase(sc.scans.begin() + 3);
  localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, {}, &n);
  EXPECT_EQ(n.between, 1u);
}

TEST(ScanLocalisation, SameOnAnyThreads) {
  const Scene sc;
  JointRefineParams one, two;
  one.threads = 1;
  two.threads = 2;
  const auto a = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, one);
  const auto b = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, two);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].second.x, b[i].second.x);
    EXPECT_EQ(a[i].second.yaw, b[i].second.yaw);
  }
}

TEST(ScanLocalisation, SameWithTheKeyframesTargetsGiven) {
  const Scene sc;
  const JointRefineParams p;
  const KeyframeTargets targets(sc.kfs, p);
  ScanLocalisationCounts n;
  const auto a = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, p);
  const auto b = localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, p, &n, &targets);
  EXPECT_EQ(n.localised, 2u);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].second.x, b[i].second.x) << i;
    EXPECT_EQ(a[i].second.y, b[i].second.y) << i;
    EXPECT_EQ(a[i].second.yaw, b[i].second.yaw) << i;
  }
}

TEST(ScanLocalisation, TargetsOfOtherKeyframesOrParametersAreNamedErrors) {
  const Scene sc;
  const JointRefineParams p;
  const auto message = [&](const std::vector<RefineKeyframe>& kfs, const JointRefineParams& q,
                           const KeyframeTargets& t) {
    try {
      localiseScans(sc.traj, kfs, sc.before, sc.after, sc.scans, q, nullptr, &t);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  std::vector<RefineKeyframe> other = sc.kfs;
  other[1].scan[10].x += 0.01;
  EXPECT_EQ(message(sc.kfs, p, KeyframeTargets(other, p)),
            "localiseScans: the keyframe targets given are of another scan at keyframe 1");
  JointRefineParams q = p;
  q.normal_radius = 0.2;
  EXPECT_NE(message(sc.kfs, q, KeyframeTargets(sc.kfs, p)).find("built with other"),
            std::string::npos);
  const std::vector<RefineKeyframe> one(sc.kfs.begin(), sc.kfs.begin() + 1);
  EXPECT_EQ(message(sc.kfs, p, KeyframeTargets(one, p)),
            "localiseScans: the keyframe targets given are of 1 keyframes, not 2");
}

TEST(ScanLocalisation, PosesThatDisagreeWithTheKeyframesOrABadPriorAreNamedErrors) {
  const Scene sc;
  try {
    localiseScans(sc.traj, sc.kfs, {sc.before[0]}, sc.after, sc.scans, {});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("localiseScans: 2 keyframes but 1 and 2 poses"),
              std::string::npos)
        << e.what();
  }
  JointRefineParams p;
  for (const double scale : {0.0, -1.0, std::numeric_limits<double>::infinity()}) {
    p.localise_prior_scale = scale;
    EXPECT_THROW(localiseScans(sc.traj, sc.kfs, sc.before, sc.after, sc.scans, p),
                 std::invalid_argument)
        << scale;
  }
}

}  // namespace
}  // namespace ispace_mapshare
