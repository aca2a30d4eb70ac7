// The global search while the robot maps: a sensor without a guess is started on the search's
// modes, kept while its pose explains the map, started again when a new map moves the best mode;
// guessed sensors, a map that does not hold the sensor's surroundings, and bad parameters are
// left alone or named.
#include <gtest/gtest.h>

#include <future>
#include <stdexcept>

#include "fixtures/synthetic_scene.h"
#include "ispace_mapshare/refine/live_global_search.h"

namespace ispace_mapshare {
namespace {

const Pose2 kSensor{6.0, 2.2, 2.0};  // in the L-shaped room, facing its long arm

SensorConfig config(bool guessed) {
  SensorConfig c;
  c.id = 0;
  c.frame = "sensor_0";
  c.has_initial_pose = guessed;
  c.initial_pose = kSensor;
  c.monitoring_range = 5.0;
  return c;
}

/** The sensor's own scans of an empty room: its local map. */
void scanRoom(MapSharing& ms, const World2D& w) {
  std::mt19937_64 rng(9);
  for (int k = 0; k < 20; ++k)
    ms.addSensorScan(0, simulateScan(w, kSensor, synthetic::fixedSensorSpec(), &rng, 0.1 * k));
  ASSERT_TRUE(ms.localMap(0));
}

/** \a w moved by (dx, dy): the same room where a drifted map would put it. */
World2D shifted(const World2D& w, double dx, double dy) {
  World2D out;
  for (const Segment& s : w.segments())
    out.addSegment({s.a.x + dx, s.a.y + dy}, {s.b.x + dx, s.b.y + dy});
  for (const Circle& c : w.circles()) out.addCircle({c.c.x + dx, c.c.y + dy}, c.r);
  return out;
}

TEST(LiveGlobalSearch, ASensorWithoutAGuessIsStartedOnTheBestModeAndThenKept) {
  const World2D w = synthetic::lShapedRoom();
  MapSharing ms({config(false)}, MapSharingParams{});
  scanRoom(ms, w);
  LiveGlobalSearcher live;
  const GridMap map = synthetic::rasterise(w, 0.1);
  int calls = 0;
  const auto robot_map = [&map, &calls] { return ++calls, map; };
  std::vector<LiveSearchEvent> ev = live.update(ms, 10.0, robot_map);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_TRUE(ev[0].seeded);
  EXPECT_FALSE(ev[0].ambiguous) << ev[0].best_score;
  ASSERT_EQ(ev[0].modes.size(), 1u);
  EXPECT_GT(ev[0].best_score, 0.7);
  const PoseError e = poseError(ms.calibration().sensors[0].pose, kSensor);
  EXPECT_LT(e.xy, 0.12);
  EXPECT_LT(rad2deg(e.yaw), 2.0);
  EXPECT_EQ(ms.status(0).search_seeds, 1);
  EXPECT_EQ(ms.calibration().sensors[0].state, SensorState::kTracking);  // seen, not converged
  // Not due again before the interval: the map is not even asked for.
  EXPECT_TRUE(live.update(ms, 15.0, robot_map).empty());
  EXPECT_EQ(calls, 1);
  // Due again: the seeded pose explains the map, kept; the next search comes later (doubled).
  ev = live.update(ms, 20.0, robot_map);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_FALSE(ev[0].seeded);
  EXPECT_GE(ev[0].current_score, 0.9 * ev[0].best_score);
  EXPECT_TRUE(live.update(ms, 35.0, robot_map).empty());
  EXPECT_EQ(live.update(ms, 40.0, robot_map).size(), 1u);
  EXPECT_EQ(live.seeds(), 1u);
  EXPECT_EQ(live.searches(), 3u);
}

TEST(LiveGlobalSearch, AMapThatMovesTheBestModeStartsTheFilterAgain) {
  const World2D w = synthetic::lShapedRoom();
  MapSharing ms({config(false)}, MapSharingParams{});
  scanRoom(ms, w);
  LiveGlobalSearcher live;
  // First the room where a drifted map put it, 2 m away; then the map closes the loop.
  const GridMap drifted = synthetic::rasterise(shifted(w, 2.0, -1.0), 0.1);
  ASSERT_TRUE(live.update(ms, 10.0, [&] { return drifted; }).at(0).seeded);
  const Pose2 moved{kSensor.x + 2.0, kSensor.y - 1.0, kSensor.yaw};
  EXPECT_LT(poseError(ms.calibration().sensors[0].pose, moved).xy, 0.12);
  const GridMap right = synthetic::rasterise(w, 0.1);
  const std::vector<LiveSearchEvent> ev = live.update(ms, 20.0, [&] { return right; });
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_TRUE(ev[0].seeded);
  EXPECT_LT(ev[0].current_score, 0.5 * ev[0].best_score);
  EXPECT_LT(poseError(ms.calibration().sensors[0].pose, kSensor).xy, 0.12);
  EXPECT_EQ(ms.status(0).search_seeds, 2);
}

TEST(LiveGlobalSearch, AJobRunOnAnotherThreadIsAppliedAsUpdateDoesAndPlannedOnce) {
  // What the companion node does: plan on its thread, run on a worker, apply on its thread.
  const World2D w = synthetic::lShapedRoom();
  const GridMap map = synthetic::rasterise(w, 0.1);
  const auto robot_map = [&map] { return map; };
  MapSharing at_once({config(false)}, MapSharingParams{});
  MapSharing split({config(false)}, MapSharingParams{});
  scanRoom(at_once, w);
  scanRoom(split, w);
  LiveGlobalSearcher a, b;
  const std::vector<LiveSearchEvent> ea = a.update(at_once, 10.0, robot_map);
  LiveSearchJob job = b.plan(split, 10.0, robot_map);
  ASSERT_EQ(job.sensors.size(), 1u);
  EXPECT_TRUE(b.plan(split, 30.0, robot_map).empty()) << "planned again while in flight";
  std::future<LiveSearchOutcome> running =
      std::async(std::launch::async, [&job] { return LiveGlobalSearcher::run(job); });
  const std::vector<LiveSearchEvent> eb = b.apply(split, running.get());
  ASSERT_EQ(ea.size(), 1u);
  ASSERT_EQ(eb.size(), 1u);
  EXPECT_TRUE(eb[0].seeded);
  EXPECT_EQ(ea[0].best_score, eb[0].best_score);
  EXPECT_EQ(ea[0].modes.at(0).x, eb[0].modes.at(0).x);
  EXPECT_EQ(ea[0].modes.at(0).yaw, eb[0].modes.at(0).yaw);
  EXPECT_EQ(split.status(0).search_seeds, 1);
  EXPECT_EQ(b.searches(), 1u);
  // Applied: on the same schedule as update()'s (not before 20 s, due at 20 s).
  EXPECT_TRUE(b.plan(split, 15.0, robot_map).empty());
  job = b.plan(split, 20.0, robot_map);
  ASSERT_EQ(job.sensors.size(), 1u);
  // The sensor is settled before the outcome comes back (the refinement placed it): the outcome
  // leaves it alone, and a failed job's sensors are planned again.
  split.applyRefinement(0, kSensor, Eigen::Matrix3d::Identity() * 1e-4, SensorState::kConverged);
  EXPECT_TRUE(b.apply(split, LiveGlobalSearcher::run(job)).empty());
  EXPECT_EQ(split.status(0).search_seeds, 1);
  MapSharing again({config(false)}, MapSharingParams{});
  scanRoom(again, w);
  LiveGlobalSearcher c;
  ASSERT_FALSE(c.plan(again, 10.0, robot_map).empty());
  EXPECT_TRUE(c.plan(again, 10.0, robot_map).empty());
  c.abandon();
  EXPECT_FALSE(c.plan(again, 10.0, robot_map).empty());
}

TEST(LiveGlobalSearch, LeavesGuessedSensorsAndMapsWithoutTheSensorsSurroundings) {
  const World2D w = synthetic::lShapedRoom();
  LiveGlobalSearcher live;
  {  // a guess: never searched, the map never asked for
    MapSharing ms({config(true)}, MapSharingParams{});
    scanRoom(ms, w);
    bool asked = false;
    EXPECT_TRUE(live.update(ms, 10.0, [&] { return asked = true, GridMap{}; }).empty());
    EXPECT_FALSE(asked);
  }
  {  // no map yet; then a map of one long wall only: searched, nothing seeded
    MapSharing ms({config(false)}, MapSharingParams{});
    scanRoom(ms, w);
    EXPECT_TRUE(live.update(ms, 10.0, [] { return GridMap{}; }).empty());
    World2D wall;
    wall.addSegment({0, 0}, {20, 0});
    const GridMap map = synthetic::rasterise(wall, 0.1);
    const std::vector<LiveSearchEvent> ev = live.update(ms, 11.0, [&] { return map; });
    ASSERT_EQ(ev.size(), 1u);
    EXPECT_FALSE(ev[0].seeded);
    EXPECT_LT(ev[0].best_score, LiveGlobalSearchParams{}.min_score);
    EXPECT_EQ(ms.status(0).search_seeds, 0);
    EXPECT_EQ(ms.calibration().sensors[0].state, SensorState::kUnseen);
  }
  {  // a symmetric room: its two modes score alike, nothing is seeded
    World2D box;
    box.addPolyline({{0, 0}, {6, 0}, {6, 4}, {0, 4}}, true);
    MapSharing ms({config(false)}, MapSharingParams{});
    std::mt19937_64 rng(9);
    const Pose2 inside{2.0, 1.5, 0.4};
    for (int k = 0; k < 20; ++k)
      ms.addSensorScan(0, simulateScan(box, inside, synthetic::fixedSensorSpec(), &rng, 0.1 * k));
    const GridMap map = synthetic::rasterise(box, 0.1);
    LiveGlobalSearcher fresh;  // `live` has searched sensor 0 of the block above just now
    const std::vector<LiveSearchEvent> ev = fresh.update(ms, 10.0, [&] { return map; });
    ASSERT_EQ(ev.size(), 1u);
    EXPECT_TRUE(ev[0].ambiguous);
    EXPECT_FALSE(ev[0].seeded);
    EXPECT_GT(ev[0].best_score, LiveGlobalSearchParams{}.min_score);
    EXPECT_EQ(ms.status(0).search_seeds, 0);
  }
  {  // placed by the robot's detections: those win, no search
    MapSharing ms({config(false)}, MapSharingParams{});
    scanRoom(ms, w);
    ms.seedFromRobot(0, kSensor, 0.1, 0.03, 5.0);
    const GridMap map = synthetic::rasterise(w, 0.1);
    LiveGlobalSearcher fresh;  // `live` has searched sensor 0 of a block above just now
    EXPECT_TRUE(fresh.update(ms, 10.0, [&] { return map; }).empty());
    ms.resetSensor(0);  // the same sensor unplaced: searched
    EXPECT_EQ(fresh.update(ms, 10.0, [&] { return map; }).size(), 1u);
  }
  {  // disabled
    LiveGlobalSearchParams p;
    p.enabled = false;
    LiveGlobalSearcher off(p);
    MapSharing ms({config(false)}, MapSharingParams{});
    scanRoom(ms, w);
    const GridMap map = synthetic::rasterise(w, 0.1);
    EXPECT_TRUE(off.update(ms, 10.0, [&] { return map; }).empty());
  }
}

TEST(LiveGlobalSearch, NamesBadParameters) {
  const auto bad = [](void (*edit)(LiveGlobalSearchParams&), const char* name) {
    LiveGlobalSearchParams p;
    edit(p);
    try {
      validate(p);
      ADD_FAILURE() << name << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  bad([](LiveGlobalSearchParams& p) { p.interval = std::nan(""); }, "interval");
  bad([](LiveGlobalSearchParams& p) { p.max_interval = 1.0; }, "max_interval");
  bad([](LiveGlobalSearchParams& p) { p.min_score = 0.0; }, "min_score");
  bad([](LiveGlobalSearchParams& p) { p.keep_ratio = 1.5; }, "keep_ratio");
  bad([](LiveGlobalSearchParams& p) { p.ambiguity_ratio = -1; }, "ambiguity_ratio");
  bad([](LiveGlobalSearchParams& p) { p.seed_sigma_xy = 0.0; }, "seed_sigma_xy");
  bad([](LiveGlobalSearchParams& p) { p.min_static_cells = 1; }, "min_static_cells");
  LiveGlobalSearchParams p;
  p.seed_sigma_yaw = -1;
  EXPECT_THROW(LiveGlobalSearcher{p}, std::invalid_argument);
}

}  // namespace
}  // namespace ispace_mapshare
