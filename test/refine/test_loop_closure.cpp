// The loop search: a drifted path around a block closed; rooms that do not match left apart.
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <stdexcept>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/joint_refinement.h"
#include "ispace_mapshare/refine/loop_closure.h"

namespace ispace_mapshare {
namespace {

/** A corridor 3 m wide around a 24 x 10 m block (a 70 m loop), with features so that no
 * stretch of it looks like another. */
World2D blockWorld() {
  World2D w;
  w.addPolyline({{0, 0}, {30, 0}, {30, 16}, {0, 16}}, true);
  w.addPolyline({{3, 3}, {27, 3}, {27, 13}, {3, 13}}, true);
  for (int k = 0; k < 6; ++k) {
    w.addBox(4.0 + 4.3 * k, 0.4, 0.6 + 0.1 * k, 0.5, 0.1 * k);     // south
    w.addBox(5.5 + 4.1 * k, 15.6, 0.5, 0.4 + 0.1 * k, -0.1 * k);   // north
  }
  for (int k = 0; k < 3; ++k) {
    w.addCircle({29.5, 3.5 + 4.0 * k}, 0.2 + 0.1 * k);  // east
    w.addBox(0.4, 4.5 + 3.5 * k, 0.5, 0.7 + 0.2 * k, 0.3 * k);  // west
  }
  return w;
}

/** Truth poses every 0.5 m around the block's corridor and 4 m past the start, turning in place
 * at the corners. */
std::vector<Pose2> loopTruth() {
  const std::vector<Point2> corners{{1.5, 1.5}, {28.5, 1.5}, {28.5, 14.5}, {1.5, 14.5},
                                    {1.5, 1.5}, {5.5, 1.5}};
  std::vector<Pose2> out;
  for (size_t c = 0; c + 1 < corners.size(); ++c) {
    const Point2 a = corners[c], b = corners[c + 1];
    const double yaw = std::atan2(b.y - a.y, b.x - a.x);
    if (!out.empty())
      for (int t = 1; t <= 3; ++t)  // the turn
        out.push_back(
            {a.x, a.y, wrapAngle(out.back().yaw + wrapAngle(yaw - out.back().yaw) / (4 - t))});
    const int n = static_cast<int>(std::round(std::hypot(b.x - a.x, b.y - a.y) / 0.5));
    for (int k = out.empty() ? 0 : 1; k <= n; ++k)
      out.push_back({a.x + (b.x - a.x) * k / n, a.y + (b.y - a.y) * k / n, yaw});
  }
  return out;
}

/** Keyframes with noiseless scans at the truth, placed by a path that drifts as odometry does
 * (3 % scale, 0.1 deg per metre and 1 % of each turn): the RBPF's path that missed the loop. */
std::vector<RefineKeyframe> driftedKeyframes(const World2D& w, const std::vector<Pose2>& truth) {
  LaserSpec spec = synthetic::robotLaserSpec();
  spec.noise_sigma = 0.0;
  std::vector<RefineKeyframe> kfs;
  Pose2 path = truth[0];
  for (size_t k = 0; k < truth.size(); ++k) {
    if (k > 0) {
      const Pose2 z = truth[k - 1].inverse().compose(truth[k]);
      const double d = std::hypot(z.x, z.y);
      path = path.compose({z.x * 1.03, z.y * 1.03, z.yaw * 1.01 + deg2rad(0.1) * d});
    }
    RefineKeyframe kf;
    kf.stamp = static_cast<double>(k);
    kf.pose = kf.odom = path;
    kf.scan = scanToPoints(simulateScan(w, truth[k], spec, nullptr));
    kfs.push_back(std::move(kf));
  }
  return kfs;
}

TEST(LoopClosure, ADriftedLoopIsClosed) {
  const World2D w = blockWorld();
  const std::vector<Pose2> truth = loopTruth();
  const std::vector<RefineKeyframe> kfs = driftedKeyframes(w, truth);
  const size_t last = kfs.size() - 1;
  ASSERT_GT(poseError(kfs[last].pose, truth[last]).xy, 2.0);  // the drift to undo
  const LoopSearchResult loops = closeLoops(kfs);
  EXPECT_GT(loops.searched, 0u);
  EXPECT_GE(loops.used, 3u);
  EXPECT_GE(loops.missed, 1u);
  for (const LoopClosure& c : loops.closures) {
    if (!c.used) continue;  // every closure kept is right (the search's lattice, then its ICP)
    const Pose2 z = truth[c.i].inverse().compose(truth[c.j]);
    EXPECT_LT(poseError(c.relative, z).xy, 0.15) << c.i << "-" << c.j;
    EXPECT_LT(rad2deg(poseError(c.relative, z).yaw), 1.5) << c.i << "-" << c.j;
  }
  EXPECT_LT(poseError(loops.poses[last], truth[last]).xy, 0.2);
  // The refinement starts from there and its own scan pairs finish the job. (They close this
  // loop without the search too: this drift is the odometry's, which consecutive scan pairs
  // undo. The RBPF's drift is its matches' and they do not; measured on real recordings,
  // BENCHMARKS.md.)
  const JointRefineResult r = refineJointly(kfs, {});
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_EQ(r.loop_search.searched, loops.searched);
  EXPECT_EQ(r.loop_search.closures, loops.used);
  for (size_t k : {size_t{5}, last - 5, last}) {  // where the loop closes
    EXPECT_LT(poseError(r.keyframes[k], truth[k]).xy, 0.03) << k;
    EXPECT_LT(rad2deg(poseError(r.keyframes[k], truth[k]).yaw), 0.3) << k;
  }
  // Far from it, the long plain stretches keep some of the odometry's 3 % scale (measured
  // 0.083 m at most, with the loop search or without it).
  for (size_t k = 0; k <= last; ++k) EXPECT_LT(poseError(r.keyframes[k], truth[k]).xy, 0.12) << k;
  JointRefineParams off;
  off.loop.enabled = false;
  EXPECT_EQ(refineJointly(kfs, {}, off).loop_search.searched, 0u);
}

TEST(LoopClosure, AClosureWhosePointsStopOverlappingStillHoldsTheLoop) {
  // No scan pairs but the loops' (sequential_pairs 0), and no pair ever overlapping enough
  // (min_pair_overlap > 1): only the odometry, which drifted the loop open by metres, and the loop
  // search's closures, each held by its own match. Dropped instead, the path would be the
  // odometry's (measured: on aces the refinement's path sprang back from 0.41 to 3.1 m).
  const World2D w = blockWorld();
  const std::vector<Pose2> truth = loopTruth();
  const std::vector<RefineKeyframe> kfs = driftedKeyframes(w, truth);
  const size_t last = kfs.size() - 1;
  JointRefineParams p;
  p.sequential_pairs = 0;
  p.min_pair_overlap = 1.01;  // more than all of its points: no pair passes
  const JointRefineResult r = refineJointly(kfs, {}, p);
  ASSERT_TRUE(r.ok) << r.message;
  ASSERT_FALSE(r.loop_keyframes.empty());  // the graph closed a loop the path missed
  EXPECT_GE(r.held_closures, 3u);
  ASSERT_GT(poseError(kfs[last].pose, truth[last]).xy, 2.0);
  EXPECT_LT(poseError(r.keyframes[last], truth[last]).xy, 0.3);
}

TEST(LoopClosure, TheGraphShutsALoopMissedByMetres) {
  // A 400 m drive, 1 m between keyframes, twice round a 50 x 50 m square, the path's heading
  // drifting 0.03 deg per metre: where it comes back it is metres off, some 100 std-devs of a
  // closure (as on aces: 5.4 m). Right closures at the revisits, and one wrong by 3 m: the right
  // ones shut the loop, the wrong one is dropped.
  std::vector<Pose2> truth;
  for (int lap = 0; lap < 2; ++lap)
    for (int side = 0; side < 4; ++side)
      for (int k = 0; k < 50; ++k) {
        const double yaw = side * kPi / 2.0;
        const Point2 c[] = {{0, 0}, {50, 0}, {50, 50}, {0, 50}};
        truth.push_back({c[side].x + k * std::cos(yaw), c[side].y + k * std::sin(yaw), yaw});
      }
  std::vector<RefineKeyframe> kfs(truth.size());
  Pose2 path = truth[0];
  for (size_t k = 0; k < truth.size(); ++k) {
    if (k > 0) {
      const Pose2 z = truth[k - 1].inverse().compose(truth[k]);
      path = path.compose({z.x, z.y, z.yaw + deg2rad(0.03) * std::hypot(z.x, z.y)});
    }
    kfs[k].stamp = static_cast<double>(k);
    kfs[k].pose = kfs[k].odom = path;
  }
  ASSERT_GT(poseError(kfs[200].pose, truth[200]).xy, 3.0);
  std::vector<LoopClosure> closures;
  for (size_t j = 200; j < truth.size(); j += 10) {
    LoopClosure c;
    c.i = j - 200, c.j = j;
    c.relative = truth[c.i].inverse().compose(truth[c.j]);
    closures.push_back(c);
  }
  LoopClosure wrong;
  wrong.i = 120, wrong.j = 330;
  wrong.relative = truth[120].inverse().compose(truth[330]).compose({3.0, 0.0, 0.0});
  closures.push_back(wrong);
  const std::vector<Pose2> poses = solveLoopGraph(kfs, closures);
  ASSERT_EQ(poses.size(), kfs.size());
  // Where the laps meet, to the millimetre; between, the chain keeps some of its drift's shape
  // (measured 0.51 m at most, 6.9 m before).
  EXPECT_LT(poseError(poses[200], truth[200]).xy, 0.01);
  for (size_t k = 0; k < kfs.size(); k += 25) EXPECT_LT(poseError(poses[k], truth[k]).xy, 0.6) << k;
  for (size_t c = 0; c + 1 < closures.size(); ++c) EXPECT_TRUE(closures[c].used) << c;
  EXPECT_FALSE(closures.back().used);
}

TEST(LoopClosure, APathThatClosedItsLoopIsLeftAsItIs) {
  // The loop matched where the path already has it: nothing missed, nothing moved.
  const World2D w = blockWorld();
  const std::vector<Pose2> truth = loopTruth();
  std::vector<RefineKeyframe> kfs = driftedKeyframes(w, truth);
  for (size_t k = 0; k < kfs.size(); ++k) kfs[k].pose = kfs[k].odom = truth[k];
  const LoopSearchResult loops = closeLoops(kfs);
  EXPECT_GE(loops.used, 3u);
  EXPECT_EQ(loops.missed, 0u);
  for (size_t k = 0; k < kfs.size(); ++k) EXPECT_EQ(loops.poses[k].x, truth[k].x) << k;
}

TEST(LoopClosure, NothingToCloseLeavesThePathAsItIs) {
  // A straight drive: no keyframe comes back near an earlier one 15 keyframes before.
  World2D w;
  w.addPolyline({{-1, -1.5}, {30, -1.5}}, false);
  w.addPolyline({{-1, 1.5}, {30, 1.5}}, false);
  for (int k = 0; k < 6; ++k) w.addBox(2.0 + 5.0 * k, 1.2, 0.4, 0.4, 0.1 * k);
  std::vector<Pose2> truth;
  for (int k = 0; k < 40; ++k) truth.push_back({0.6 * k, 0.0, 0.0});
  const std::vector<RefineKeyframe> kfs = driftedKeyframes(w, truth);
  const LoopSearchResult loops = closeLoops(kfs);
  EXPECT_EQ(loops.used, 0u);
  ASSERT_EQ(loops.poses.size(), kfs.size());
  for (size_t k = 0; k < kfs.size(); ++k) {
    EXPECT_EQ(loops.poses[k].x, kfs[k].pose.x);
    EXPECT_EQ(loops.poses[k].yaw, kfs[k].pose.yaw);
  }
}

TEST(LoopClosure, ParametersOutOfRangeAreNamedErrors) {
  LoopSearchParams p;
  p.min_score = 1.5;
  EXPECT_THROW(validateLoopSearchParams(p), std::invalid_argument);
  p = {};
  p.sigma_xy = 0.0;
  try {
    closeLoops({}, p);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("sigma_xy"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(validateLoopSearchParams(LoopSearchParams{}));
}

TEST(LoopClosure, ARevisitBeyondTheWindowsReachIsClosedOnceTheLoopBeforeItIs) {
  // Round the block and along its south corridor again. The path comes back 1 m north of the
  // truth (it stretched the west corridor), and slips 1 m more to the north from x = 12 to 28 on
  // the second pass. With windows of at most 1.2 m and 0.5 m of slack, the first search closes the
  // second pass where it is within a window's reach; the rest, up to 2 m off, is nobody's
  // candidate, and its graph leaves the second pass's end 0.3-0.6 m from the first lap; from
  // there, the second search closes it.
  const World2D w = blockWorld();
  const size_t lap = loopTruth().size();
  std::vector<Pose2> truth = loopTruth();
  for (int k = 1; k <= 46; ++k) truth.push_back({5.5 + 0.5 * k, 1.5, 0.0});  // to x = 28.5
  LaserSpec spec = synthetic::robotLaserSpec();
  spec.noise_sigma = 0.0;
  std::vector<RefineKeyframe> kfs;
  for (size_t k = 0; k < truth.size(); ++k) {
    const Pose2& t = truth[k];
    double dy = 0.0;  // along the west corridor (x = 1.5, y 14.5 -> 1.5), then held
    if (k > lap / 2 && t.x < 2.0 && t.y > 1.5) dy = (14.5 - t.y) / 13.0;
    else if (k > lap / 2) dy = 1.0;
    if (k >= lap) dy += std::clamp((t.x - 12.0) / 16.0, 0.0, 1.0);  // the slip, x 12 -> 28
    RefineKeyframe kf;
    kf.stamp = static_cast<double>(k);
    kf.pose = kf.odom = {t.x, t.y + dy, t.yaw};
    kf.scan = scanToPoints(simulateScan(w, t, spec, nullptr));
    kfs.push_back(std::move(kf));
  }
  const size_t last = kfs.size() - 1;
  ASSERT_NEAR(poseError(kfs[last].pose, truth[last]).xy, 2.0, 1e-9);
  LoopSearchParams p;
  p.radius_max = 1.2;
  p.overlap_distance = 0.5;
  p.searches = 1;
  const LoopSearchResult one = closeLoops(kfs, p);
  p.searches = 3;
  const LoopSearchResult three = closeLoops(kfs, p);
  EXPECT_EQ(one.searches, 1);
  EXPECT_GE(three.searches, 2);
  EXPECT_GT(three.searched, one.searched);
  EXPECT_GT(three.used, one.used);
  // The second half of the second pass against the first lap at the same place (x 20 - 28):
  // where the graph puts the two relative to each other (the graph bends both laps alike, so
  // not against the truth: the refinement's own pairs finish that).
  const auto revisit = [&](const std::vector<Pose2>& poses, size_t j) {
    size_t i = 0;  // the first lap's south corridor (heading east, y = 1.5)
    for (size_t k = 1; k < lap / 2; ++k)
      if (truth[k].yaw == 0.0 && truth[k].y == 1.5 &&
          std::abs(truth[k].x - truth[j].x) < std::abs(truth[i].x - truth[j].x))
        i = k;
    const Pose2 z = truth[i].inverse().compose(truth[j]);
    return poseError(poses[i].inverse().compose(poses[j]), z).xy;
  };
  for (size_t j = lap + 33; j <= last; j += 4) {  // (measured 0.31-0.62 m; 0-0.04 m)
    EXPECT_GT(revisit(one.poses, j), 0.25) << j;
    EXPECT_LT(revisit(three.poses, j), 0.05) << j;
  }
  for (const LoopClosure& c : three.closures) {
    if (!c.used) continue;
    const Pose2 z = truth[c.i].inverse().compose(truth[c.j]);
    EXPECT_LT(poseError(c.relative, z).xy, 0.15) << c.i << "-" << c.j;
  }
}

TEST(LoopClosure, ClosuresNotOfTheKeyframesAreNamed) {
  const World2D w = blockWorld();
  std::vector<Pose2> truth = loopTruth();
  truth.resize(40);
  const std::vector<RefineKeyframe> kfs = driftedKeyframes(w, truth);
  std::vector<LoopClosure> closures(2);
  closures[0].i = 3, closures[0].j = 30;
  closures[0].relative = truth[3].inverse().compose(truth[30]);
  closures[1] = closures[0];
  closures[1].j = 40;  // one past the last keyframe
  EXPECT_EQ(closureProblem({closures[0]}, kfs.size()), "");
  try {
    solveLoopGraph(kfs, closures);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("closure 1 (3 - 40) is not of 40 keyframes"),
              std::string::npos)
        << e.what();
  }
  closures[1].i = 30, closures[1].j = 3;  // the wrong way round
  EXPECT_NE(closureProblem(closures, kfs.size()).find("closure 1 (30 - 3)"), std::string::npos);
  closures[1] = closures[0];
  closures[1].relative.yaw = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(closureProblem(closures, kfs.size()).find("closure 1 (3 - 30)'s relative pose"),
            std::string::npos);
  // The joint rounds, given them: the input back, named (never an index past the path).
  closures[1].j = 400;
  closures[1].relative = closures[0].relative;
  const JointRefineResult r = refineJointRounds(kfs, {}, JointRefineParams{}, closures, {});
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("closure 1 (3 - 400) is not of 40 keyframes"), std::string::npos)
      << r.message;
  ASSERT_EQ(r.keyframes.size(), kfs.size());
  EXPECT_EQ(r.keyframes[20].x, kfs[20].pose.x);
}

TEST(LoopClosure, AKeyframeNotFiniteIsNamedAndThePathLeftAsGiven) {
  const World2D w = blockWorld();
  std::vector<RefineKeyframe> kfs = driftedKeyframes(w, loopTruth());
  kfs[20].pose.x = std::numeric_limits<double>::quiet_NaN();
  const LoopSearchResult nan = closeLoops(kfs);
  EXPECT_NE(nan.skipped.find("keyframe 20's pose is not finite"), std::string::npos)
      << nan.skipped;
  EXPECT_EQ(nan.searched, 0u);
  ASSERT_EQ(nan.poses.size(), kfs.size());
  EXPECT_EQ(nan.poses[30].x, kfs[30].pose.x);
  kfs[20].pose = kfs[20].odom;
  kfs[25].odom.yaw = std::numeric_limits<double>::infinity();
  EXPECT_NE(closeLoops(kfs).skipped.find("keyframe 25's odometry"), std::string::npos);
  // Finite but absurd (a pose 1e200 m away): its submaps are too large to search, the rest
  // are searched; no throw (it had been std::length_error from the submap's grid).
  kfs[25].odom = kfs[25].pose;
  kfs[20].pose.x = 1e200;
  LoopSearchResult far;
  ASSERT_NO_THROW(far = closeLoops(kfs));
  EXPECT_TRUE(far.skipped.empty());
  EXPECT_GT(far.searched, 0u);
  EXPECT_EQ(far.poses.size(), kfs.size());
}

}  // namespace
}  // namespace ispace_mapshare
