// mapshare_replay and mapshare_simulate as a user runs them: strict options, and one regression
// bag per defect of the replay (each a copy of a short simulated bag with one thing wrong).
#include <gtest/gtest.h>

#include <regex>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <tf2_msgs/TFMessage.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <algorithm>
#include <functional>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/ros/tools/args.h"
#include "ispace_mapshare/ros/tools/replay_tool.h"
#include "ispace_mapshare/io/trajectory_io.h"
#include "ispace_mapshare/ros/tools/eval_tool.h"
#include "ispace_mapshare/ros/tools/import_tool.h"
#include "ispace_mapshare/ros/tools/simulate_tool.h"
#include "ispace_mapshare/slam/slam_engine.h"

using namespace ispace_mapshare;

namespace {
// Per process: two suites on one machine (a plain and a sanitized build) must not share it.
const std::string kDir = "/tmp/ispace_mapshare_test_replay_" + std::to_string(getpid());

bool parse(std::vector<std::string> words, ReplayOptions& o) {
  words.insert(words.begin(), "mapshare_replay");
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(&w[0]);
  return parseReplayArgs(static_cast<int>(argv.size()), argv.data(), o);
}

int simulate(std::vector<std::string> words) {
  words.insert(words.begin(), "mapshare_simulate");
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(&w[0]);
  return runSimulateTool(static_cast<int>(argv.size()), argv.data());
}

/** Copies the first \a seconds of the base bag into \a out, letting \a edit change, drop (return
 * false) or add messages. */
using Edit = std::function<bool(const rosbag::MessageInstance&, rosbag::Bag&)>;
void copyBag(const std::string& out, double seconds, const Edit& edit) {
  rosbag::Bag in(kDir + "/sim/scenario.bag", rosbag::bagmode::Read);
  rosbag::Bag o(out, rosbag::bagmode::Write);
  rosbag::View view(in);
  const ros::Time end = view.getBeginTime() + ros::Duration(seconds);
  for (const rosbag::MessageInstance& m : view) {
    if (m.getTime() > end) break;
    if (edit(m, o)) o.write(m.getTopic(), m.getTime(), m);
  }
}

std::string readReport(const std::string& dir) { return readFile(dir + "/report.json"); }
size_t scansUsed(const std::string& report) {
  const auto k = report.find("\"scans\": ");
  return k == std::string::npos ? 0 : std::stoul(report.substr(k + 9));
}

class Replay : public ::testing::Test {
 protected:
  static void TearDownTestSuite() { std::system(("rm -rf " + kDir).c_str()); }
  static void SetUpTestSuite() {
    ASSERT_EQ(std::system(("rm -rf " + kDir + " && mkdir -p " + kDir).c_str()), 0);
    ASSERT_EQ(simulate({"--scenario",
                        std::string(ISPACE_MAPSHARE_SOURCE_DIR) +
                            "/config/scenarios/paper_corridor.yaml",
                        "--seed", "4", "--robot-rate", "5", "--sensor-rate", "2", "--out",
                        kDir + "/sim"}),
              EXIT_SUCCESS);
  }
  int run(const std::string& bag, const std::string& out, std::vector<std::string> extra = {}) {
    ReplayOptions o;
    std::vector<std::string> w{"--bag",  bag,         "--sensors", kDir + "/sim/sensors.yaml",
                               "--out",  kDir + "/" + out, "--no-figures", "--quiet"};
    w.insert(w.end(), extra.begin(), extra.end());
    if (!parse(w, o)) return -1;
    return runReplay(o);
  }
};
}  // namespace

TEST(ReplayArgs, StrictValuesNameTheOption) {
  ReplayOptions o;
  EXPECT_TRUE(parse({"--bag", "b", "--out", "o", "--particles", "50", "--seed", "0",
                     "--scan-topic", "base_scan", "--odom-frame", "/odom"},
                    o));
  EXPECT_EQ(o.particles, 50);
  EXPECT_EQ(o.seed, 0u);
  EXPECT_EQ(o.scan_topic, "/base_scan");
  EXPECT_EQ(o.odom_frame, "odom");
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{"--bag", "b", "--out", "o", "--particles", "1e3"},
        {"--bag", "b", "--out", "o", "--particles", "100000"},
        {"--bag", "b", "--out", "o", "--particles", "0"},
        {"--bag", "b", "--out", "o", "--seed", "-1"},
        {"--bag", "b", "--out", "o", "--max-range", "five"},
        {"--bag", "b", "--out", "--no-figures"},
        {"--bag", "b", "--out", "o", "--mode", "fancy"},
        {"--bag", "b", "--out", "o", "--typo"},
        {"--bag", "b"}}) {
    ReplayOptions x;
    EXPECT_FALSE(parse(bad, x)) << bad.back();
  }
  try {
    args::parseInteger("--particles", "12abc", 1, 10);
    FAIL();
  } catch (const args::ArgError& e) {
    EXPECT_NE(std::string(e.what()).find("--particles '12abc'"), std::string::npos) << e.what();
  }
}

TEST(ReplayArgs, ProfilesFillWhatTheCommandLineDoesNotGive) {
  ReplayOptions real, paper, over;
  ASSERT_TRUE(parse({"--bag", "b", "--out", "o"}, real));  // the default: real
  EXPECT_EQ(real.profile, "real");
  EXPECT_NE(real.ini.find("/config/real.ini"), std::string::npos) << real.ini;
  EXPECT_DOUBLE_EQ(real.robot_max_range, 30.0);
  ASSERT_TRUE(parse({"--bag", "b", "--out", "o", "--profile", "paper"}, paper));
  EXPECT_NE(paper.ini.find("/config/paper.ini"), std::string::npos) << paper.ini;
  EXPECT_DOUBLE_EQ(paper.robot_max_range, 5.0);
  EXPECT_EQ(paper.particles, 0);  // the ini's sampleSize (30)
  // --config, --max-range and --particles override it, before or after --profile.
  ASSERT_TRUE(parse({"--max-range", "12", "--config", "my.ini", "--bag", "b", "--out", "o",
                     "--profile", "paper", "--particles", "40"},
                    over));
  EXPECT_EQ(over.ini, "my.ini");
  EXPECT_DOUBLE_EQ(over.robot_max_range, 12.0);
  EXPECT_EQ(over.particles, 40);
  ReplayOptions bad;
  EXPECT_FALSE(parse({"--bag", "b", "--out", "o", "--profile", "fast"}, bad));
  // Both profiles' inis load with the strict key checks of SlamEngine.
  for (const char* name : {"real", "paper"}) {
    const Profile pr = loadProfile(name);
    SlamEngineParams sp;
    sp.ini_file = pr.ini;
    sp.robot_max_range = pr.max_range;
    EXPECT_NO_THROW(SlamEngine{sp}) << name;
  }
}

TEST(ReplayArgs, OutFolderCheckedBeforeAnyWork) {
  EXPECT_NO_THROW(args::ensureWritableDir(kDir + "/new/deeper"));
  writeFileAtomic(kDir + "/a_file", "x");
  EXPECT_THROW(args::ensureWritableDir(kDir + "/a_file"), args::ArgError);
  EXPECT_THROW(args::ensureWritableDir(kDir + "/a_file/sub"), args::ArgError);
}

TEST(SimulateArgs, BadArgumentsFail) {
  EXPECT_EQ(simulate({"--random-building", "3", "--out", kDir + "/s", "--seed", "x"}),
            EXIT_FAILURE);
  EXPECT_EQ(simulate({"--random-building", "3"}), EXIT_FAILURE);
  EXPECT_EQ(simulate({"--random-building", "3", "--out", kDir + "/s", "--guess-error", "1"}),
            EXIT_FAILURE);
  // Contradictions: hard views are the random buildings', and no guess cannot have an error.
  EXPECT_EQ(simulate({"--scenario",
                      std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/scenarios/views.yaml", "--out",
                      kDir + "/s", "--hard-views"}),
            EXIT_FAILURE);
  EXPECT_EQ(simulate({"--random-building", "3", "--out", kDir + "/s", "--no-guess",
                      "--guess-error", "1,5"}),
            EXIT_FAILURE);
  EXPECT_EQ(simulate({"--help"}), EXIT_SUCCESS);
}

// Regressions: a 1-beam scan (aborted MRPT), a scan stamped 5 s in the past (stalled the queue:
// 179 of 1670 scans used), /tf_static recorded after the first scans, sensor scans in a wrong
// frame. Each is dropped alone; every other scan is used.
TEST_F(Replay, BadScansAreDroppedAloneAndLateStaticsUsedFromTheStart) {
  ASSERT_EQ(run(kDir + "/sim/scenario.bag", "clean"), EXIT_SUCCESS);
  const size_t clean = scansUsed(readReport(kDir + "/clean"));
  ASSERT_GT(clean, 300u);

  std::vector<tf2_msgs::TFMessage> statics;
  int scans = 0;
  copyBag(kDir + "/bad.bag", 1e9, [&](const rosbag::MessageInstance& m, rosbag::Bag& o) {
    if (m.getTopic() == "/tf_static") {
      statics.push_back(*m.instantiate<tf2_msgs::TFMessage>());
      return false;  // written later, after 20 scans
    }
    if (m.getTopic() == "/sensor_1/scan") {
      auto s = *m.instantiate<sensor_msgs::LaserScan>();
      s.header.frame_id = "sensor_2";  // a miswired unit
      o.write(m.getTopic(), m.getTime(), s);
      return false;
    }
    if (m.getTopic() != "/scan") return true;
    if (++scans == 20)
      for (const auto& t : statics) o.write("/tf_static", m.getTime(), t);
    if (scans == 100) {
      auto one = *m.instantiate<sensor_msgs::LaserScan>();
      one.angle_max = one.angle_min;
      one.ranges.resize(1);
      one.header.stamp += ros::Duration(0.001);
      o.write("/scan", m.getTime(), one);
    }
    if (scans == 150) {
      auto old = *m.instantiate<sensor_msgs::LaserScan>();
      old.header.stamp -= ros::Duration(5.0);
      o.write("/scan", m.getTime(), old);
    }
    return true;
  });
  ASSERT_EQ(run(kDir + "/bad.bag", "bad"), EXIT_SUCCESS);
  const std::string rep = readReport(kDir + "/bad");
  EXPECT_EQ(scansUsed(rep), clean) << rep;
  const Calibration c = loadCalibrationYaml(kDir + "/bad/calibration.yaml");
  for (const auto& e : c.sensors)
    if (e.id == 1) {
      EXPECT_EQ(e.state, SensorState::kUnseen) << "scans in a wrong frame were used";
    }
}

TEST_F(Replay, ThePosesBetweenKeyframesAreMatchedToThem) {
  // At 5 Hz about half the robot's scans fall between two keyframes (0.25 m apart): each is
  // matched to the refined keyframes around it, which brings the trajectory closer to the truth
  // than moving it rigidly with the keyframe before (localise_scans = 0).
  const std::string truth = kDir + "/sim/ground_truth.tum";
  ASSERT_EQ(run(kDir + "/sim/scenario.bag", "loc", {"--ground-truth-trajectory", truth}),
            EXIT_SUCCESS);
  // The default profile's ini with one [JointRefinement] key more, replayed into \a name.
  const auto runWith = [&](const std::string& name, const std::string& key) {
    const std::string ini = kDir + "/" + name + ".ini";
    writeFileAtomic(ini, readFile(std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/real.ini") +
                             "\n[JointRefinement]\n" + key + "\n");
    return run(kDir + "/sim/scenario.bag", name,
               {"--ground-truth-trajectory", truth, "--config", ini});
  };
  ASSERT_EQ(runWith("noloc", "localise_scans = 0"), EXIT_SUCCESS);
  const std::string a = readReport(kDir + "/loc"), b = readReport(kDir + "/noloc");
  const auto counts = [](const std::string& rep, size_t& between, size_t& localised) {
    std::smatch m;
    const std::regex re(
        "\"scans_localised\": \\{\"between_keyframes\": (\\d+), \"localised\": (\\d+)");
    if (!std::regex_search(rep, m, re)) return false;
    between = std::stoul(m[1]);
    localised = std::stoul(m[2]);
    return true;
  };
  const auto ate = [](const std::string& rep) {
    const auto k = rep.find("\"slam\": {\"ate_rmse_m\": ");
    return k == std::string::npos ? -1.0 : std::stod(rep.substr(k + 24));
  };
  size_t between = 0, localised = 0;
  ASSERT_TRUE(counts(a, between, localised)) << a;
  EXPECT_GT(between, scansUsed(a) / 4) << a;
  EXPECT_GT(localised, 9 * between / 10) << a;
  // With joint rounds the keyframes can move after the sensors' stage: the poses between them
  // are matched after it (without, beside it): the same poses localised either way.
  ASSERT_EQ(runWith("rounds", "joint_rounds = 2"), EXIT_SUCCESS);
  const std::string c = readReport(kDir + "/rounds");
  size_t between_r = 0, localised_r = 0;
  ASSERT_TRUE(counts(c, between_r, localised_r)) << c;
  EXPECT_EQ(between_r, between) << c;
  EXPECT_GT(localised_r, 9 * between_r / 10) << c;
  EXPECT_LT(ate(c), 0.9 * ate(b)) << c;
  ASSERT_TRUE(counts(b, between, localised)) << b;
  EXPECT_EQ(between, 0u) << b;
  EXPECT_GT(ate(a), 0.0) << a;
  EXPECT_LT(ate(a), 0.9 * ate(b)) << "localised " << ate(a) << " m, not " << ate(b) << " m";
  // The phase after the bag, step by step: the steps account for it (and nothing twice; the
  // poses between keyframes ran beside the sensors' stage, their step is the wait for them).
  std::smatch m;
  ASSERT_TRUE(std::regex_search(a, m, std::regex("\"phase_s\": ([0-9.e-]+)"))) << a;
  const double phase = std::stod(m[1]);
  const std::regex step_re("\"phase_steps_s\": \\{\"path\": ([0-9.e-]+), \"robot_fits\": "
                           "([0-9.e-]+), \"sensors\": ([0-9.e-]+), \"localise\": ([0-9.e-]+), "
                           "\"map\": ([0-9.e-]+), \"searches\": ([0-9.e-]+)\\}");
  ASSERT_TRUE(std::regex_search(a, m, step_re)) << a;
  double sum = 0.0;
  for (int k = 1; k <= 6; ++k) {
    EXPECT_GE(std::stod(m[k]), 0.0) << m[0];
    sum += std::stod(m[k]);
  }
  EXPECT_GT(std::stod(m[1]), 0.0) << m[0];  // the path ran
  EXPECT_LE(sum, phase + 1e-3) << m[0] << " vs " << phase;
  EXPECT_GE(sum, 0.8 * phase) << m[0] << " vs " << phase;
  ASSERT_TRUE(std::regex_search(
      a, m, std::regex("\"scans_localised\": \\{[^}]*\"seconds\": ([0-9.e-]+)\\}")))
      << a;
  EXPECT_GT(std::stod(m[1]), 0.0) << m[0];  // its own time, whichever thread it ran on
}

TEST_F(Replay, ARunThatUsesNoScanFails) {
  copyBag(kDir + "/no_scan.bag", 20.0,
          [](const rosbag::MessageInstance& m, rosbag::Bag&) { return m.getTopic() != "/scan"; });
  EXPECT_NE(run(kDir + "/no_scan.bag", "no_scan"), EXIT_SUCCESS);
  EXPECT_NE(run(kDir + "/sim/scenario.bag", "typo", {"--scan-topic", "/scna"}), EXIT_SUCCESS);
  EXPECT_NE(run(kDir + "/missing.bag", "missing"), EXIT_SUCCESS);
  // Every robot scan +Inf (a laser that returns nothing): no scan was of any use.
  copyBag(kDir + "/all_inf.bag", 20.0, [](const rosbag::MessageInstance& m, rosbag::Bag& o) {
    if (m.getTopic() != "/scan") return true;
    auto s = *m.instantiate<sensor_msgs::LaserScan>();
    std::fill(s.ranges.begin(), s.ranges.end(), std::numeric_limits<float>::infinity());
    o.write("/scan", m.getTime(), s);
    return false;
  });
  EXPECT_NE(run(kDir + "/all_inf.bag", "all_inf"), EXIT_SUCCESS);
}

TEST_F(Replay, AnInterruptedRunWritesWhatItProcessedAndSaysSo) {
  const std::string out = kDir + "/interrupted";
  const std::string bag = kDir + "/sim/scenario.bag", sensors = kDir + "/sim/sensors.yaml";
  // What a run killed between files left there: a stale temporary file and an old manifest.
  ASSERT_EQ(std::system(("mkdir -p " + out).c_str()), 0);
  writeFileAtomic(out + "/calibration.yaml.tmp.AbC123", "half a file");
  writeFileAtomic(out + "/manifest.json", "{\"complete\": true, \"files\": [{\"name\": \"old.png\"}]}");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execl(MAPSHARE_REPLAY, MAPSHARE_REPLAY, "--bag", bag.c_str(), "--sensors", sensors.c_str(),
          "--out", out.c_str(), "--no-figures", "--quiet", static_cast<char*>(nullptr));
    _exit(127);
  }
  usleep(1500 * 1000);  // well into the bag (the whole replay takes several seconds)
  kill(pid, SIGINT);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by the signal instead of finishing";
  EXPECT_EQ(WEXITSTATUS(status), 130);
  const std::string rep = readReport(out);
  EXPECT_NE(rep.find("\"interrupted\": true"), std::string::npos) << rep;
  EXPECT_GT(scansUsed(rep), 0u);
  EXPECT_NO_THROW(loadCalibrationYaml(out + "/calibration.yaml"));
  EXPECT_NE(readFile(out + "/trajectory.tum").find(" "), std::string::npos);
  // A new manifest, written last, lists this run's files; the stale temporary file is gone.
  const std::string manifest = readFile(out + "/manifest.json");
  EXPECT_NE(manifest.find("\"interrupted\": true"), std::string::npos) << manifest;
  EXPECT_NE(manifest.find("\"calibration.yaml\""), std::string::npos) << manifest;
  EXPECT_EQ(manifest.find("old.png"), std::string::npos) << manifest;
  EXPECT_NE(::access((out + "/calibration.yaml.tmp.AbC123").c_str(), F_OK), 0);
}

// Regression: a bag damaged inside (here 64 kB of its middle overwritten, the index intact: a
// bad disk or a copy that went wrong) aborted the replay on an uncaught rosbag::BagException.
TEST_F(Replay, ADamagedBagFailsNamingItAndKeepsWhatWasRead) {
  std::string bytes = readFile(kDir + "/sim/scenario.bag");
  ASSERT_GT(bytes.size(), 1000000u);
  bytes.replace(bytes.size() / 2, 65536, std::string(65536, '\xff'));
  const std::string bag = kDir + "/damaged.bag";
  writeFileAtomic(bag, bytes);
  testing::internal::CaptureStderr();
  const int rc = run(bag, "damaged");
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(rc, EXIT_FAILURE);
  EXPECT_NE(err.find("cannot be read to its end"), std::string::npos) << err;
  EXPECT_NE(err.find(bag), std::string::npos) << err;
  const std::string rep = readReport(kDir + "/damaged");
  EXPECT_NE(rep.find("\"read_error\""), std::string::npos) << rep;
  EXPECT_GT(scansUsed(rep), 0u);  // the first half was used
  EXPECT_NO_THROW(loadCalibrationYaml(kDir + "/damaged/calibration.yaml"));
}

TEST_F(Replay, TheTermWithoutItsMapTypeInTheIniIsAnError) {
  const std::string ini = kDir + "/no_term.ini";
  std::string text = readFile(std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/paper.ini");
  const std::string key = "distributedSensorsMap_count = 1";
  ASSERT_NE(text.find(key), std::string::npos);
  writeFileAtomic(ini, text.replace(text.find(key), key.size(), "distributedSensorsMap_count = 0"));
  EXPECT_NE(run(kDir + "/sim/scenario.bag", "no_term", {"--config", ini}), EXIT_SUCCESS);
  EXPECT_EQ(run(kDir + "/sim/scenario.bag", "no_term_none", {"--config", ini, "--mode", "none"}),
            EXIT_SUCCESS);
}

namespace {
int tool(int (*fn)(int, char**), std::vector<std::string> words) {
  words.insert(words.begin(), "tool");
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(&w[0]);
  return fn(static_cast<int>(argv.size()), argv.data());
}

/** The 40-scan Intel excerpt imported (corrected, odometry seed 3) into a fresh DIR/bag. */
bool importIntelExcerpt(const std::string& dir) {
  const std::string log =
      std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/test/fixtures/carmen/intel_excerpt.log.gz";
  return std::system(("rm -rf " + dir).c_str()) == 0 &&
         tool(runImportTool, {"--carmen", log, "--out", dir + "/bag", "--seed", "3",
                              "--corrected", "yes"}) == EXIT_SUCCESS;
}
}  // namespace

// A real recording end to end: 40 scans of the Intel lab (SICK LMS, 180 deg) imported from the
// CARMEN log, replayed at 20 m range, scored against the log's corrected trajectory.
TEST(RealLog, ImportReplayEvaluate) {
  const std::string dir = kDir + "_intel";
  ASSERT_TRUE(importIntelExcerpt(dir));
  const auto gt = loadTum(dir + "/bag/ground_truth.tum");
  EXPECT_EQ(loadTum(dir + "/bag/odometry.tum").size(), 40u);
  ASSERT_EQ(gt.size(), 40u);
  EXPECT_NEAR(gt.front().second.x, 0.0, 1e-9);  // in the frame of the first pose
  // The synthesised odometry drifts; the bag has the package's layout.
  rosbag::Bag bag(dir + "/bag/log.bag", rosbag::bagmode::Read);
  rosbag::View scans(bag, rosbag::TopicQuery("/scan"));
  EXPECT_EQ(scans.size(), 40u);
  rosbag::View statics(bag, rosbag::TopicQuery("/tf_static"));
  ASSERT_EQ(statics.getConnections().size(), 1u);  // latched, for `rosbag play`
  EXPECT_EQ(statics.getConnections()[0]->header->at("latching"), "1");
  bag.close();
  ReplayOptions o;
  ASSERT_TRUE(parse({"--bag", dir + "/bag/log.bag", "--out", dir + "/rep", "--max-range", "20",
                     "--ground-truth-trajectory", dir + "/bag/ground_truth.tum", "--no-figures",
                     "--quiet"},
                    o));
  ASSERT_EQ(runReplay(o), EXIT_SUCCESS);
  ASSERT_EQ(tool(runEvalTool, {"--trajectory", dir + "/rep/trajectory.tum", "--ground-truth",
                               dir + "/bag/ground_truth.tum", "--json", dir + "/eval.json"}),
            EXIT_SUCCESS);
  const std::string j = readFile(dir + "/eval.json");
  const auto num = [&j](const std::string& key) {
    const auto k = j.find("\"" + key + "\": ");
    return k == std::string::npos ? -1.0 : std::stod(j.substr(k + key.size() + 4));
  };
  // 40 scans, 27 m of the lab: the SLAM stays within decimetres of the corrected trajectory.
  EXPECT_GE(num("matched"), 39.0);
  EXPECT_LT(num("ate_rmse_m"), 0.15) << j;
  EXPECT_LT(num("relations_rot_deg"), 2.0) << j;
  // The local relations (pairs within 2 m): the excerpt's consecutive scans are ~0.7 m apart.
  EXPECT_GT(num("local_relations_used"), 30.0) << j;
  EXPECT_LT(num("local_relations_trans_m"), 0.15) << j;
  // Bad input: a malformed log is an error naming its line; a missing one fails.
  const std::string bad = dir + "/bad.log";
  writeFileAtomic(bad, "FLASER 3 1 2 3\n");
  EXPECT_EQ(tool(runImportTool, {"--carmen", bad, "--out", dir + "/bad"}), EXIT_FAILURE);
  // The excerpt keeps one ODOM line per scan, no anchors: --odometry log refuses it, writes no
  // bag; an unknown --odometry is an error too.
  const std::string log =
      std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/test/fixtures/carmen/intel_excerpt.log.gz";
  EXPECT_EQ(tool(runImportTool, {"--carmen", log, "--out", dir + "/own", "--corrected", "yes",
                                 "--odometry", "log"}),
            EXIT_FAILURE);
  EXPECT_FALSE(std::ifstream(dir + "/own/log.bag").good());
  EXPECT_EQ(tool(runImportTool, {"--carmen", log, "--out", dir + "/own", "--corrected", "yes",
                                 "--odometry", "wheels"}),
            EXIT_FAILURE);
  EXPECT_EQ(tool(runEvalTool, {"--trajectory", dir + "/rep/trajectory.tum", "--ground-truth",
                               bad}),
            EXIT_FAILURE);
  // Poses all farther than 2 m apart have no local relations: said and counted, not an error
  // (the whole-building relations still score them).
  const std::string sparse = dir + "/sparse.tum";
  writeFileAtomic(sparse, "1 0 0 0 0 0 0 1\n2 3 0 0 0 0 0 1\n3 6 0 0 0 0 0 1\n");
  ASSERT_EQ(tool(runEvalTool, {"--trajectory", sparse, "--ground-truth", sparse, "--json",
                               dir + "/sparse.json"}),
            EXIT_SUCCESS);
  const std::string sj = readFile(dir + "/sparse.json");
  EXPECT_NE(sj.find("\"local_relations_used\": 0, \"local_relations_total\": 0"),
            std::string::npos)
      << sj;
  EXPECT_NE(sj.find("\"relations_used\": "), std::string::npos) << sj;
  std::system(("rm -rf " + dir).c_str());
}

// Fixed sensors in a real building: the Intel excerpt's structure, two sensors mounted on its
// walls, their scans ray-cast along the corrected trajectory; the replay places them.
TEST(RealLog, FixedSensorsInTheLoggedBuilding) {
  const std::string dir = kDir + "_intel_fixed";
  ASSERT_TRUE(importIntelExcerpt(dir));
  ASSERT_EQ(tool(runSimulateTool,
                 {"--from-log", dir + "/bag", "--out", dir + "/sim", "--sensors", "2"}),
            EXIT_SUCCESS);
  const auto truth = loadGroundTruthSensors(dir + "/sim/ground_truth.yaml");
  ASSERT_EQ(truth.size(), 2u);
  EXPECT_FALSE(readFile(dir + "/sim/world.yaml").empty());
  // The log's own messages, plus each sensor at 10 Hz over the log's 131 s.
  {
    rosbag::Bag bag(dir + "/sim/scenario.bag", rosbag::bagmode::Read);
    EXPECT_EQ(rosbag::View(bag, rosbag::TopicQuery("/scan")).size(), 40u);
    for (const char* topic : {"/sensor_0/scan", "/sensor_1/scan"}) {
      rosbag::View v(bag, rosbag::TopicQuery(topic));
      EXPECT_NEAR(static_cast<double>(v.size()), 1306.0, 2.0) << topic;
    }
  }
  ReplayOptions o;
  ASSERT_TRUE(parse({"--bag", dir + "/sim/scenario.bag", "--sensors", dir + "/sim/sensors.yaml",
                     "--ground-truth", dir + "/sim/ground_truth.yaml", "--out", dir + "/rep",
                     "--max-range", "20", "--ground-truth-trajectory",
                     dir + "/sim/ground_truth.tum", "--no-figures", "--quiet"},
                    o));
  ASSERT_EQ(runReplay(o), EXIT_SUCCESS);
  const Calibration cal = loadCalibrationYaml(dir + "/rep/calibration.yaml");
  ASSERT_EQ(cal.sensors.size(), 2u);
  for (const CalibrationEntry& e : cal.sensors) {
    // 40 scans of the robot, guesses up to 1 m off: decimetres (the benchmark measures more).
    EXPECT_EQ(e.state, SensorState::kConverged) << e.id;
    EXPECT_LT(poseError(e.pose, truth.at(e.id)).xy, 0.3) << e.id;
  }
  EXPECT_NE(readFile(dir + "/rep/report.json").find("\"local_error\""), std::string::npos);
  EXPECT_NE(readFile(dir + "/rep/report.json").find("\"aligned_error\""), std::string::npos);
  // Given poses are used as they are; bad input is a named error.
  ASSERT_EQ(tool(runSimulateTool, {"--from-log", dir + "/bag", "--out", dir + "/given",
                                   "--sensor-pose", "3,1.5,90", "--no-guess"}),
            EXIT_SUCCESS);
  const auto given = loadGroundTruthSensors(dir + "/given/ground_truth.yaml");
  ASSERT_EQ(given.size(), 1u);
  EXPECT_NEAR(given.at(0).x, 3.0, 1e-9);
  EXPECT_NEAR(rad2deg(given.at(0).yaw), 90.0, 1e-9);
  EXPECT_EQ(readFile(dir + "/given/sensors.yaml").find("initial_pose"), std::string::npos);
  EXPECT_EQ(tool(runSimulateTool, {"--from-log", dir + "/bag", "--out", dir + "/x",
                                   "--sensor-pose", "3,1.5"}),
            EXIT_FAILURE);
  EXPECT_EQ(tool(runSimulateTool, {"--from-log", dir + "/bag", "--out", dir + "/x", "--people",
                                   "3"}),
            EXIT_FAILURE);
  EXPECT_EQ(tool(runSimulateTool, {"--random-building", "2", "--out", dir + "/x", "--sensors",
                                   "3"}),
            EXIT_FAILURE);
  EXPECT_EQ(tool(runSimulateTool, {"--from-log", dir + "/nothing", "--out", dir + "/x"}),
            EXIT_FAILURE);
  // A log without the laser's mount (/tf_static) cannot place its scans: a named error, no bag.
  ASSERT_EQ(std::system(("mkdir -p " + dir + "/nomount && cp " + dir + "/bag/ground_truth.tum " +
                         dir + "/nomount/")
                            .c_str()),
            0);
  {
    rosbag::Bag in(dir + "/bag/log.bag", rosbag::bagmode::Read);
    rosbag::Bag out(dir + "/nomount/log.bag", rosbag::bagmode::Write);
    for (const rosbag::MessageInstance& m : rosbag::View(in))
      if (m.getTopic() != "/tf_static") out.write(m.getTopic(), m.getTime(), m);
  }
  EXPECT_EQ(tool(runSimulateTool, {"--from-log", dir + "/nomount", "--out", dir + "/nm"}),
            EXIT_FAILURE);
  EXPECT_NE(std::system(("test -e " + dir + "/nm/scenario.bag").c_str()), 0);
  std::system(("rm -rf " + dir).c_str());
}

// No initial guess anywhere: the filters start global, the refinement finds them inconsistent or
// the global search places them; a converged sensor must be right.
/** The sensors of the base bag without any initial guess (a sensors YAML next to it). */
std::string sensorsWithoutGuesses() {
  const std::string yaml = kDir + "/sensors_no_guess.yaml";
  std::string text, line;
  std::istringstream in(readFile(kDir + "/sim/sensors.yaml"));
  while (std::getline(in, line))
    if (line.find("initial_pose:") == std::string::npos && line.find("initial_sigma:") == std::string::npos)
      text += line + "\n";
  writeFileAtomic(yaml, text);
  return yaml;
}

/** Every converged sensor of \a dir's calibration within \a xy / \a yaw_deg of the truth;
 * returns how many converged. */
int checkConverged(const std::string& dir, const std::string& truth_yaml, double xy, double yaw_deg) {
  const Calibration c = loadCalibrationYaml(dir + "/calibration.yaml");
  const auto truth = loadGroundTruthSensors(truth_yaml);
  int converged = 0;
  for (const auto& e : c.sensors) {
    if (e.state != SensorState::kConverged) continue;
    ++converged;
    const PoseError pe = poseError(e.pose, truth.at(e.id));
    EXPECT_LT(pe.xy, xy) << dir << ": sensor " << e.id << " converged " << pe.xy << " m off";
    EXPECT_LT(rad2deg(pe.yaw), yaw_deg) << dir << ": sensor " << e.id;
  }
  return converged;
}

TEST_F(Replay, WithoutInitialGuessesTheGlobalSearchPlacesTheSensors) {
  ReplayOptions o;  // the robot's detections off: the static maps alone
  ASSERT_TRUE(parse({"--bag", kDir + "/sim/scenario.bag", "--sensors", sensorsWithoutGuesses(),
                     "--out", kDir + "/no_guess", "--ground-truth", kDir + "/sim/ground_truth.yaml",
                     "--no-figures", "--quiet", "--no-robot-detection"},
                    o));
  ASSERT_EQ(runReplay(o), EXIT_SUCCESS);
  EXPECT_GE(checkConverged(kDir + "/no_guess", kDir + "/sim/ground_truth.yaml", 0.1, 1.0), 3);
  const std::string rep = readReport(kDir + "/no_guess");
  EXPECT_NE(rep.find("\"why\": \"no initial guess\""), std::string::npos);
  EXPECT_EQ(rep.find("\"fit\": true"), std::string::npos);  // no detection was used
}

TEST_F(Replay, WithoutInitialGuessesTheRobotsBodyPlacesTheSensors) {
  ReplayOptions o;
  ASSERT_TRUE(parse({"--bag", kDir + "/sim/scenario.bag", "--sensors", sensorsWithoutGuesses(),
                     "--out", kDir + "/no_guess_robot", "--ground-truth",
                     kDir + "/sim/ground_truth.yaml", "--no-figures", "--quiet"},
                    o));
  ASSERT_EQ(runReplay(o), EXIT_SUCCESS);
  EXPECT_EQ(checkConverged(kDir + "/no_guess_robot", kDir + "/sim/ground_truth.yaml", 0.1, 1.0), 4);
  const std::string rep = readReport(kDir + "/no_guess_robot");
  // Placed from the robot's detections: no final global search was needed. While the robot
  // mapped, the detections and the live global search restarted the filters (a filter that
  // starts global is mostly elsewhere): at least two of the four, the detections at least one.
  EXPECT_EQ(rep.find("\"why\": \"no initial guess\""), std::string::npos);
  const auto count = [&rep](const std::regex& re) {
    return std::distance(std::sregex_iterator(rep.begin(), rep.end(), re), std::sregex_iterator());
  };
  EXPECT_GE(count(std::regex("\"robot_seeds\": [1-9]")), 1)
      << "filters restarted from the robot's detections while mapping";
  EXPECT_LE(count(std::regex("\"robot_seeds\": 0, \"search_seeds\": 0")), 2)
      << "filters restarted while mapping (detections or the live global search)";
  // The clock offsets are estimated and saved (this bag's clocks agree).
  for (const auto& e : loadCalibrationYaml(kDir + "/no_guess_robot/calibration.yaml").sensors) {
    if (std::isfinite(e.clock_offset)) {
      EXPECT_LT(std::abs(e.clock_offset), 0.1) << e.id;
    }
  }
}

/** The views scenario (config/scenarios/views.yaml): a corridor sensor, one behind a door, a
 * sparse one, a low one and one whose clock is 80 ms ahead, none with a guess. With the
 * detections of the robot every one is placed within the SLAM's own error (ATE 0.036 m on this
 * bag) and the clock offset is recovered; without them the corridor sensor cannot be placed
 * along the corridor and is not reported converged. */
TEST(Views, TheRobotResolvesDegenerateViewsAndTheClockOffset) {
  const std::string dir = kDir + "_views";
  ASSERT_EQ(std::system(("rm -rf " + dir + " && mkdir -p " + dir).c_str()), 0);
  ASSERT_EQ(simulate({"--scenario", std::string(ISPACE_MAPSHARE_SOURCE_DIR) + "/config/scenarios/views.yaml",
                      "--seed", "1", "--robot-rate", "10", "--sensor-rate", "5", "--out", dir + "/sim"}),
            EXIT_SUCCESS);
  for (const bool robot : {true, false}) {
    SCOPED_TRACE(robot ? "with the detections of the robot" : "without");
    const std::string out = dir + (robot ? "/robot" : "/static");
    std::vector<std::string> w{"--bag", dir + "/sim/scenario.bag", "--sensors", dir + "/sim/sensors.yaml",
                               "--ground-truth", dir + "/sim/ground_truth.yaml", "--out", out,
                               "--no-figures", "--quiet"};
    if (!robot) w.push_back("--no-robot-detection");
    ReplayOptions o;
    ASSERT_TRUE(parse(w, o));
    ASSERT_EQ(runReplay(o), EXIT_SUCCESS);
    const Calibration c = loadCalibrationYaml(out + "/calibration.yaml");
    ASSERT_EQ(c.sensors.size(), 5u);
    if (!robot) {  // the corridor sensor (id 0): two parallel walls, nothing along them
      EXPECT_NE(c.sensors[0].state, SensorState::kConverged);
      continue;
    }
    EXPECT_EQ(checkConverged(out, dir + "/sim/ground_truth.yaml", 0.1, 0.5), 5);
    ASSERT_TRUE(std::isfinite(c.sensors[4].clock_offset));
    EXPECT_NEAR(c.sensors[4].clock_offset, 0.08, 0.03);
  }
  std::system(("rm -rf " + dir).c_str());
}
