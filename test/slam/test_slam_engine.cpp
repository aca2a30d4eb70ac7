#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <map>

#include <unistd.h>

#include "ispace_mapshare/core/local_map_builder.h"
#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/slam/slam_engine.h"

using namespace ispace_mapshare;

namespace {
std::string readFileOrEmpty(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
}  // namespace

namespace {
const std::string kIni =
    std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/paper.ini";
// The pose of a grid around \a c (+-xy_half in steps, +-yaw_half deg in steps) where f peaks.
Pose2 argmaxAround(const Pose2& c, double xy_half, double xy_step, double yaw_half_deg,
                   double yaw_step_deg, const std::function<double(const Pose2&)>& f) {
  double top = -std::numeric_limits<double>::max();
  Pose2 arg = c;
  for (double dx = -xy_half; dx <= xy_half + 1e-9; dx += xy_step)
    for (double dy = -xy_half; dy <= xy_half + 1e-9; dy += xy_step)
      for (double dyaw = -yaw_half_deg; dyaw <= yaw_half_deg + 1e-9; dyaw += yaw_step_deg) {
        const Pose2 q{c.x + dx, c.y + dy, c.yaw + deg2rad(dyaw)};
        const double v = f(q);
        if (v > top) {
          top = v;
          arg = q;
        }
      }
  return arg;
}
}  // namespace

// The term must pull a robot particle towards the pose that agrees with the sensors: built from
// the sensors' own scans of the paper corridor, its log-likelihood over robot poses around the
// truth peaks within a few centimetres of the truth, for every sensor.
TEST(SlamEngine, DistributedSensorTermPeaksAtTheTruePose) {
  ScenarioConfig cfg = loadScenarioYaml(std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                                        "/config/scenarios/paper_corridor.yaml");
  std::vector<LocalMapBuilder> builders(cfg.sensors.size());
  std::vector<std::pair<Pose2, LaserScan2D>> robot_scans;
  Pose2 truth;
  simulate(cfg, 1, [&](const ScenarioEvent& ev) {
    if (ev.type == ScenarioEvent::kSensorScan) builders[ev.sensor_index].insertScan(*ev.scan);
    if (ev.type == ScenarioEvent::kGroundTruth) truth = ev.pose;
    if (ev.type == ScenarioEvent::kRobotScan && robot_scans.size() < 2000)
      robot_scans.push_back({truth, *ev.scan});
  });
  for (size_t i = 0; i < cfg.sensors.size(); ++i) {
    const Pose2 sp = cfg.sensors[i].actual;
    const SharedSensor s{cfg.sensors[i].config.id, sp, 1.0, builders[i].build(), true};
    // The robot scan taken closest to the sensor.
    size_t best = 0;
    for (size_t k = 0; k < robot_scans.size(); ++k)
      if (std::hypot(robot_scans[k].first.x - sp.x, robot_scans[k].first.y - sp.y) <
          std::hypot(robot_scans[best].first.x - sp.x, robot_scans[best].first.y - sp.y))
        best = k;
    const Pose2 rt = robot_scans[best].first;
    const auto pts = scanToPoints(robot_scans[best].second, cfg.robot.laser_pose, 5.0);
    DistributedSensorTermParams p;
    p.decimation = 1;
    const Pose2 arg = argmaxAround(rt, 0.3, 0.05, 8.0, 1.0, [&](const Pose2& q) {
      return distributedSensorLogLikelihood({s}, pts, q, p);
    });
    const PoseError e = poseError(arg, rt);
    auto explain = [&](const Pose2& q) {
      std::vector<Point2> local;
      transformPoints(sp.inverse().compose(q), pts, local);
      const SlopeResult sr = compareSlope(s.map->representativePoints(), local, p.comparison.slope);
      const CorrespondenceResult cr = countCorrespondences(*s.map, local, p.comparison.correspondence);
      return "slope " + std::to_string(rad2deg(sr.diff)) + " deg (pairing " +
             std::to_string(sr.final_assoc_dist) + " m), matched " +
             std::to_string(cr.matched_points) + ", conflicts " +
             std::to_string(cr.conflict_points) + " of " + std::to_string(local.size());
    };
    SCOPED_TRACE("at the truth: " + explain(rt) + "; at the peak: " + explain(arg));
    // Position is sharp (within about a cell); in yaw the matched-cell count at 100 mm cells is
    // flat over a few degrees (sensor 1 of the paper scenario peaks 2 deg off): known, see the
    // issue notes. Sensor 0 peaks 0.11 m off since the simulator draws the robot as its
    // rectangular footprint (it was a disc): the robot stands in its view for the 3 s
    // lead-in and again at the end, and its flat faces are hit in the same cells every scan.
    EXPECT_LE(e.xy, 0.12) << "sensor " << i;
    EXPECT_LE(rad2deg(e.yaw), 5.01) << "sensor " << i;
    std::cout << "sensor " << i << ": peak " << e.xy << " m, " << rad2deg(e.yaw)
              << " deg from the truth\n";
    // The optional structure-distance term peaks near the truth too (sensor 1 of this scenario:
    // 0.11 m / 1.5 deg off, a bias of its local map's walls seen at grazing angles; see notes).
    DistributedSensorTermParams pf = p;
    pf.comparison.match_weight = 0.0;
    pf.field_weight = 1.0;
    DistributedSensorTermParams without_field = pf;
    without_field.field_weight = 0.0;
    const Pose2 farg = argmaxAround(rt, 0.2, 0.05, 4.0, 0.5, [&](const Pose2& q) {
      return distributedSensorLogLikelihood({s}, pts, q, pf) -
             distributedSensorLogLikelihood({s}, pts, q, without_field);
    });
    const PoseError fe = poseError(farg, rt);
    EXPECT_LE(fe.xy, 0.15) << "structure term, sensor " << i;
    EXPECT_LE(rad2deg(fe.yaw), 2.01) << "structure term, sensor " << i;
    // And a sensor with no confidence adds nothing.
    SharedSensor off = s;
    off.confidence = 0.0;
    EXPECT_EQ(distributedSensorLogLikelihood({off}, pts, rt, p), 0.0);
  }
}

TEST(SlamEngine, ProducesMapTrajectoryAndCovariance) {
  ScenarioConfig cfg = loadScenarioYaml(std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                                        "/config/scenarios/paper_corridor.yaml");
  cfg.robot.waypoints.resize(1);
  SlamEngineParams p;
  p.ini_file = kIni;
  p.particles = 10;
  SlamEngine slam(p);
  EXPECT_TRUE(slam.hasDistributedSensorsMap());
  Pose2 odom;
  std::vector<Pose2> truth;
  simulate(cfg, 1, [&](const ScenarioEvent& ev) {
    if (ev.type == ScenarioEvent::kOdometry) odom = ev.pose;
    if (ev.type == ScenarioEvent::kGroundTruth) truth.push_back(ev.pose);
    if (ev.type == ScenarioEvent::kRobotScan)
      slam.processScan(*ev.scan, odom, cfg.robot.laser_pose, {});
  });
  EXPECT_EQ(slam.particlePoses().size(), 10u);
  const auto traj = slam.trajectory();
  ASSERT_EQ(traj.size(), truth.size());
  EXPECT_LT(poseError(traj.back().second, truth.back()).xy, 0.3);
  // The RBPF steps alone (what ~trajectory carries): fewer poses, each one of trajectory()'s.
  const auto steps = slam.keyframeTrajectory();
  EXPECT_EQ(static_cast<int>(steps.size()), slam.keyframes());
  EXPECT_LT(steps.size(), traj.size() / 2);
  std::map<double, Pose2> by_stamp(traj.begin(), traj.end());
  for (const auto& [t, q] : steps) {
    ASSERT_TRUE(by_stamp.count(t)) << t;
    EXPECT_EQ(by_stamp[t].x, q.x);
    EXPECT_EQ(by_stamp[t].yaw, q.yaw);
  }
  // posesAt (what ~poses_at answers): trajectory() at the stamps asked for, none elsewhere.
  const double mid = traj[traj.size() / 2].first, last = traj.back().first;
  std::vector<Pose2> at;
  const std::vector<bool> found =
      slam.posesAt({mid, last + 1e-7, mid + 0.001, -5.0, std::nan("")}, at);
  ASSERT_EQ(found.size(), 5u);
  ASSERT_EQ(at.size(), 5u);
  EXPECT_TRUE(found[0]);
  EXPECT_TRUE(found[1]);  // within 1 us
  EXPECT_FALSE(found[2]);
  EXPECT_FALSE(found[3]);
  EXPECT_FALSE(found[4]);
  EXPECT_EQ(at[0].x, by_stamp[mid].x);
  EXPECT_EQ(at[0].y, by_stamp[mid].y);
  EXPECT_EQ(at[1].yaw, traj.back().second.yaw);
  const GridMap m = slam.map();
  ASSERT_FALSE(m.empty());
  EXPECT_NEAR(m.resolution, 0.1, 1e-6);
  int occupied = 0;
  for (float v : m.occupancy) occupied += v > 0.65f;
  EXPECT_GT(occupied, 50);
  const Eigen::Matrix3d C = slam.poseCovariance();
  EXPECT_TRUE(C.allFinite());
  EXPECT_GE(C(0, 0), 0.0);
  // map -> odom -> base_link = the current pose.
  const Pose2 back = slam.mapToOdom().compose(odom);
  EXPECT_NEAR(back.x, slam.currentPose().x, 1e-9);
  // Bad input is refused without a crash.
  LaserScan2D bad;
  EXPECT_FALSE(slam.processScan(bad, odom, cfg.robot.laser_pose, {}));
  EXPECT_FALSE(slam.processScan(LaserScan2D{}, {std::nan(""), 0, 0}, cfg.robot.laser_pose, {}));
}

// The particles are matched, weighed and given the scan on several threads ([ImprovedProposal]
// threads); the draws stay in particle order and each particle's weight and map are its own, so
// the trajectory is the same, bit for bit, with 1 or 3.
TEST(SlamEngine, SameResultWithAnyNumberOfThreads) {
  ScenarioConfig cfg = loadScenarioYaml(std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                                        "/config/scenarios/paper_corridor.yaml");
  cfg.robot.waypoints.resize(2);
  const std::string text = readFileOrEmpty(kIni);
  const std::string key = "threads = 0";
  ASSERT_NE(text.find(key), std::string::npos);
  std::vector<std::vector<std::pair<double, Pose2>>> runs;
  for (const char* threads : {"threads = 1", "threads = 3"}) {
    std::string t = text;
    t.replace(t.find(key), key.size(), threads);
    const std::string path = "/tmp/ispace_mapshare_threads_" + std::to_string(getpid()) + ".ini";
    {
      std::ofstream f(path);
      f << t;
    }
    SlamEngineParams p;
    p.ini_file = path;
    p.particles = 8;
    SlamEngine slam(p);
    Pose2 odom;
    simulate(cfg, 3, [&](const ScenarioEvent& ev) {
      if (ev.type == ScenarioEvent::kOdometry) odom = ev.pose;
      if (ev.type == ScenarioEvent::kRobotScan)
        slam.processScan(*ev.scan, odom, cfg.robot.laser_pose, {});
    });
    std::remove(path.c_str());
    runs.push_back(slam.trajectory());
    EXPECT_GT(slam.keyframes(), 5);
  }
  ASSERT_EQ(runs[0].size(), runs[1].size());
  for (size_t k = 0; k < runs[0].size(); ++k) {
    EXPECT_EQ(runs[0][k].second.x, runs[1][k].second.x) << k;
    EXPECT_EQ(runs[0][k].second.yaw, runs[1][k].second.yaw) << k;
  }
}

// Between two RBPF steps the wheels' odometry was chained as it came: wheels that slip moved
// every particle's prediction beyond the proposal's window by the next step (measured on a real
// log at 4 Hz: 0.1 m per scan forward while the robot backed up 0.1 m, 25 scans, the map torn).
// With [ImprovedProposal] track_scans (profile real) a scan between two steps whose wheels' step
// does not fit the previous scan is matched there. Here, the same: a 4 Hz laser, 0.4 m/s along
// the paper corridor, and for 3 s the encoders count the motion backwards.
TEST(SlamEngine, TrackedScansFollowTheRobotWhereTheWheelsSlip) {
  ScenarioConfig cfg = loadScenarioYaml(std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                                        "/config/scenarios/paper_corridor.yaml");
  cfg.robot.waypoints.resize(2);
  cfg.robot.laser.rate = 4.0;
  const std::string real = std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/real.ini";
  std::string text = readFileOrEmpty(real);
  const std::string key = "track_scans = 1";
  ASSERT_NE(text.find(key), std::string::npos);
  const std::string off = "/tmp/ispace_mapshare_untracked_" + std::to_string(getpid()) + ".ini";
  {
    std::ofstream f(off);
    f << text.replace(text.find(key), key.size(), "track_scans = 0");
  }
  constexpr double kSlipFrom = 6.0, kSlipTo = 9.0;  // s
  std::map<std::string, double> error_after, error_end;
  std::map<std::string, std::pair<size_t, size_t>> tracked;
  double slip_metres = 0.0;
  for (const std::string& ini : {real, off}) {
    SlamEngineParams p;
    p.ini_file = ini;
    p.particles = 8;
    p.robot_max_range = 30.0;
    SlamEngine slam(p);
    Pose2 wheels, last_true_odom;
    bool have = false;
    std::vector<std::pair<double, Pose2>> truth;  // at each scan
    simulate(cfg, 2, [&](const ScenarioEvent& ev) {
      if (ev.type == ScenarioEvent::kOdometry) {
        Pose2 d = have ? last_true_odom.inverse().compose(ev.pose) : Pose2{};
        if (ev.t >= kSlipFrom && ev.t < kSlipTo) d = {-d.x, -d.y, d.yaw};  // counted backwards
        wheels = have ? wheels.compose(d) : ev.pose;
        last_true_odom = ev.pose;
        have = true;
      }
      if (ev.type == ScenarioEvent::kGroundTruth) truth.emplace_back(ev.t, ev.pose);
      if (ev.type == ScenarioEvent::kRobotScan)
        slam.processScan(*ev.scan, wheels, cfg.robot.laser_pose, {});
    });
    const auto traj = slam.trajectory();
    ASSERT_EQ(traj.size(), truth.size());
    size_t after = 0, from = 0;
    for (size_t k = 0; k < truth.size(); ++k) {
      if (truth[k].first < kSlipFrom) from = k;
      if (truth[k].first < kSlipTo) after = k;
    }
    slip_metres = std::hypot(truth[after].second.x - truth[from].second.x,
                             truth[after].second.y - truth[from].second.y);
    error_after[ini] = poseError(traj[after].second, truth[after].second).xy;
    error_end[ini] = poseError(traj.back().second, truth.back().second).xy;
    tracked[ini] = slam.trackedScans();
  }
  std::remove(off.c_str());
  EXPECT_GT(slip_metres, 1.0);
  EXPECT_GT(error_after[off], 0.3);  // the wheels' 2 x 1.2 m, partly caught by the steps
  EXPECT_LT(error_after[real], 0.05);
  EXPECT_LT(error_end[real], 0.05);
  EXPECT_EQ(tracked[off].first, 0u);
  EXPECT_GT(tracked[real].second, 3u);  // the slipping scans between steps corrected
  EXPECT_GE(tracked[real].first, tracked[real].second);
}

// Regressions: "distributedSensorsMap_cuont" turned the term off silently; sampleSize = 0 aborted.
TEST(SlamEngine, MisspeltMapCountAndZeroParticlesAreNamedErrors) {
  const std::string good =
      readFileOrEmpty(std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/paper.ini");
  ASSERT_FALSE(good.empty());
  auto withReplaced = [&](const std::string& from, const std::string& to) {
    std::string t = good;
    const auto k = t.find(from);
    EXPECT_NE(k, std::string::npos) << from;
    t.replace(k, from.size(), to);
    const std::string path = "/tmp/ispace_mapshare_variant.ini";
    FILE* f = std::fopen(path.c_str(), "w");
    std::fputs(t.c_str(), f);
    std::fclose(f);
    SlamEngineParams p;
    p.ini_file = path;
    return p;
  };
  try {
    SlamEngine s(withReplaced("distributedSensorsMap_count", "distributedSensorsMap_cuont"));
    FAIL();
  } catch (const MapTypeError& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'distributedSensorsMap_count'"),
              std::string::npos)
        << e.what();
  }
  // A typo in a section the package owns ([ImprovedProposal], [MotionModel], the plugin's).
  try {
    SlamEngine s(withReplaced("match_sigma = ", "match_sigam = "));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("did you mean 'match_sigma'"), std::string::npos)
        << e.what();
  }
  // The proposal's window search: out-of-range values are named, not clamped.
  for (const char* bad : {"search_below = 1.5", "search_stride = 0", "search_xy = -0.1",
                          "search_yaw_step_deg = 0", "track_below = 1.2", "track_min_gain = -1",
                          "track_min_std_xy = -0.05", "track_min_std_yaw_deg = nan",
                          "track_accept = 1.5", "track_search_yaw_deg = 200"}) {
    try {
      SlamEngine s(withReplaced("edge_margin = 0.5", std::string("edge_margin = 0.5\n") + bad));
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("[ImprovedProposal]"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(std::string(bad).substr(0, 6)), std::string::npos)
          << e.what();
    }
  }
  // The proposal's threads (the profile's own line): out of range is named.
  try {
    SlamEngine s(withReplaced("threads = 0 ", "threads = 300 "));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()),
              "[ImprovedProposal] threads = 300: must be from 0 (one per core) to 256");
  }
  for (const char* bad : {"sampleSize         = 0", "sampleSize         = lots"}) {
    try {
      SlamEngine s(withReplaced("sampleSize         = 30", bad));
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("sampleSize"), std::string::npos) << e.what();
    }
  }
}

std::string profileIni(const std::string& profile) {
  return std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/" + profile + ".ini";
}

/** Engine parameters for \a profile's ini with \a lines appended under [\a section]. */
SlamEngineParams withIniSection(const std::string& profile, const std::string& section,
                                const std::string& lines) {
  const std::string path = "/tmp/ispace_mapshare_" + profile + "_" + section + "_variant.ini";
  FILE* f = std::fopen(path.c_str(), "w");
  const std::string text =
      readFileOrEmpty(profileIni(profile)) + "\n[" + section + "]\n" + lines + "\n";
  std::fputs(text.c_str(), f);
  std::fclose(f);
  SlamEngineParams p;
  p.ini_file = path;
  return p;
}

// The companion node refines with loadJointRefineParams(~config): the profile's refinement, as
// mapshare_replay's engine reads it (the paper profile's points per scan and held scale had
// reached the replay only).
TEST(SlamEngine, TheCompanionReadsTheProfilesRefinementAsTheEngineDoes) {
  for (const char* profile : {"paper", "real"}) {
    SCOPED_TRACE(profile);
    const JointRefineParams q = loadJointRefineParams(profileIni(profile));
    SlamEngineParams p;
    p.ini_file = profileIni(profile);
    const SlamEngine s(p);
    const JointRefineParams& e = s.refineParams();
    EXPECT_EQ(q.points_per_scan, e.points_per_scan);
    EXPECT_EQ(q.sequential_pairs, e.sequential_pairs);
    EXPECT_EQ(q.sequential_max_turn, e.sequential_max_turn);
    EXPECT_EQ(q.odom_scale_std, e.odom_scale_std);
    EXPECT_EQ(q.odom_a1, e.odom_a1);
    EXPECT_EQ(q.odom_a3, e.odom_a3);
    EXPECT_EQ(q.odom_min_std_yaw, e.odom_min_std_yaw);
    EXPECT_EQ(q.loop.threads, e.loop.threads);
  }
  const JointRefineParams paper = loadJointRefineParams(profileIni("paper"));
  EXPECT_EQ(paper.odom_scale_std, 0.0);
  EXPECT_NE(paper.odom_scale_std, JointRefineParams{}.odom_scale_std);  // the profile's own
  EXPECT_EQ(loadJointRefineParams(profileIni("real")).odom_scale_std,
            JointRefineParams{}.odom_scale_std);
  // A missing file, a misspelt key, a bad value: named errors.
  const auto message = [](const std::string& file) {
    try {
      loadJointRefineParams(file);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("/nonexistent/paper.ini").find("does not exist"), std::string::npos);
  EXPECT_NE(message("").find("does not exist"), std::string::npos);
  // Each [JointRefinement] line of a profile's ini: the error names what is wrong.
  const std::vector<std::array<const char*, 3>> bad = {
      {"paper", "odom_scale_sdt = 0.1", "did you mean 'odom_scale_std'"},
      {"real", "odom_drift_std_deg_per_m = -1", "odom_*_std >= 0"},
      {"real", "sequential_pairs = 0", "sequential_pairs >= 1"},
      {"real", "sequential_max_turn_deg = -5", "sequential_max_turn_deg"},
      {"real", "localise_prior_scale = 0", "localise_prior_scale finite and > 0"},
      {"paper", "localise_prior_scale = inf", "localise_prior_scale finite and > 0"},
      {"real", "odom_huber = -1", "odom_huber finite and >= 0"},
      {"paper", "odom_huber = nan", "odom_huber finite and >= 0"},
      {"real", "localise_scans = on", "localise_scans = on: must be true, false, yes, no"},
      {"paper", "loop_search = maybe", "loop_search = maybe: must be"},
      {"real", "threads = -1", "threads = -1: must be from 0 (one per core) to 256"}};
  for (const auto& [profile, line, what] : bad)
    EXPECT_NE(message(withIniSection(profile, "JointRefinement", line).ini_file).find(what),
              std::string::npos)
        << line;
  const JointRefineParams set = loadJointRefineParams(
      withIniSection("real", "JointRefinement", "sequential_pairs = 3\nsequential_max_turn_deg = 45")
          .ini_file);
  EXPECT_EQ(set.sequential_pairs, 3);
  EXPECT_NEAR(set.sequential_max_turn, deg2rad(45.0), 1e-12);
  EXPECT_TRUE(set.localise_scans);  // the default
  for (const auto& [value, expected] : std::vector<std::pair<const char*, bool>>{
           {"no", false}, {"TRUE", true}, {"0", false}, {"1", true}, {" yes ", true}, {"0   ; a comment", false}})
    EXPECT_EQ(loadJointRefineParams(withIniSection("real", "JointRefinement",
                                                   std::string("odom_calibration = ") + value)
                                        .ini_file)
                  .odom_calibration,
              expected)
        << value;
  const JointRefineParams loc = loadJointRefineParams(
      withIniSection("real", "JointRefinement", "localise_scans = 0\nlocalise_prior_scale = 5")
          .ini_file);
  EXPECT_FALSE(loc.localise_scans);
  EXPECT_DOUBLE_EQ(loc.localise_prior_scale, 5.0);
  EXPECT_DOUBLE_EQ(set.odom_huber, 5.0);  // the default
  // The threads: one per core unless set; the loop search's with them.
  EXPECT_EQ(set.threads, hardwareThreads());
  EXPECT_EQ(set.loop.threads, hardwareThreads());
  const JointRefineParams three =
      loadJointRefineParams(withIniSection("real", "JointRefinement", "threads = 3").ini_file);
  EXPECT_EQ(three.threads, 3);
  EXPECT_EQ(three.loop.threads, 3);
  EXPECT_DOUBLE_EQ(
      loadJointRefineParams(withIniSection("real", "JointRefinement", "odom_huber = 0").ini_file)
          .odom_huber,
      0.0);
}

TEST(SlamEngine, JointRefinementConflictClearanceIsReadAndChecked) {
  ASSERT_FALSE(readFileOrEmpty(profileIni("paper")).empty());
  auto withRefinement = [](const std::string& lines) {
    return withIniSection("paper", "JointRefinement", lines);
  };
  {
    SlamEngine s(withRefinement("conflict_clearance = 0.2\nmax_conflict_ratio = 0.3"));
    EXPECT_DOUBLE_EQ(s.refineParams().conflict_clearance, 0.2);
    EXPECT_DOUBLE_EQ(s.refineParams().max_conflict_ratio, 0.3);
  }
  EXPECT_DOUBLE_EQ(SlamEngine(withRefinement("")).refineParams().conflict_clearance, 0.1);
  EXPECT_DOUBLE_EQ(SlamEngine(withRefinement("")).refineParams().restart_shift, 0.15);
  EXPECT_DOUBLE_EQ(SlamEngine(withRefinement("restart_shift = 0")).refineParams().restart_shift,
                   0.0);
  for (const char* bad : {"conflict_clearance = -1", "conflict_clearance = nan",
                          "restart_shift = -0.1", "restart_shift = nan", "restart_shift = 6"}) {
    const std::string key = std::string(bad).substr(0, std::string(bad).find(' '));
    try {
      SlamEngine s(withRefinement(bad));
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  }
}

TEST(SlamEngine, JointRefinementLoopSearchIsReadAndChecked) {
  ASSERT_FALSE(readFileOrEmpty(profileIni("real")).empty());
  auto withRefinement = [](const std::string& lines) {
    return withIniSection("real", "JointRefinement", lines);
  };
  {
    const SlamEngine s(withRefinement(""));
    EXPECT_TRUE(s.refineParams().loop.enabled);
    EXPECT_EQ(s.refineParams().loop.min_index_gap, s.refineParams().min_loop_index_gap);
  }
  {
    const SlamEngine s(
        withRefinement("loop_search = false\nloop_min_score = 0.7\nloop_stride = 3"));
    EXPECT_FALSE(s.refineParams().loop.enabled);
    EXPECT_DOUBLE_EQ(s.refineParams().loop.min_score, 0.7);
    EXPECT_EQ(s.refineParams().loop.stride, 3);
  }
  using Case = std::pair<const char*, const char*>;  // an ini line, what its error names
  for (const auto& [bad, name] : {Case{"loop_min_score = 1.5", "min_score"},
                                  Case{"loop_resolution = -1", "resolution"},
                                  Case{"loop_radius_max = nan", "radius_max"},
                                  Case{"loop_serach = true", "loop_search"}}) {
    try {
      SlamEngine s(withRefinement(bad));
      FAIL() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
}

TEST(SlamEngine, IniAskingForAnUnknownMapTypeFails) {
  const std::string ini = "/tmp/ispace_mapshare_bad.ini";
  FILE* f = std::fopen(ini.c_str(), "w");
  std::fputs("[MappingApplication]\noccupancyGrid_count=1\nnoSuchMap_count=1\n", f);
  std::fclose(f);
  SlamEngineParams p;
  p.ini_file = ini;
  try {
    SlamEngine s(p);
    FAIL();
  } catch (const MapTypeError& e) {
    EXPECT_NE(std::string(e.what()).find("noSuchMap"), std::string::npos);
  }
}
