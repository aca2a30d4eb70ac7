#include "ispace_mapshare/ros/tools/simulate_tool.h"

#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <sys/stat.h>
#include <tf2_msgs/TFMessage.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <tuple>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/ros/bag_layout.h"
#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/trajectory_io.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/robot_step.h"
#include "ispace_mapshare/ros/tools/args.h"
#include "ispace_mapshare/ros/tools/bag_writer.h"

namespace ispace_mapshare {

namespace {

const char* kUsage =
    "usage: mapshare_simulate (--scenario FILE | --random-building N_SENSORS) --out DIR [options]\n"
    "  --seed N             random seed (default 1); the same seed gives the same bag\n"
    "  --robot-rate HZ      override the robot laser rate\n"
    "  --sensor-rate HZ     override every fixed sensor's rate\n"
    "  --people N           random building: number of people (default 4)\n"
    "  --dropout P          every laser returns NaN for a fraction P of its beams\n"
    "  --perfect            exact odometry and noiseless ranges (what the SLAM itself adds)\n"
    "  --no-people          nobody walks through the scene\n"
    "  --guess-error M,DEG  initial guesses drawn (per seed) up to M metres and DEG degrees off "
    "the\n"
    "                       actual poses (random buildings: default 1.0,10; scenarios: as "
    "written)\n"
    "  --no-guess           no initial_pose for any sensor (the robot and the global search\n"
    "                       find them)\n"
    "  --hard-views         random building: the sensors get, in turn, an ordinary view, a plain\n"
    "                       corridor, a room seen through its door, a sparse hall, a low mount\n"
    "                       beside the path and a clock 80 ms ahead (ground_truth.yaml: view)\n"
    "Writes DIR/scenario.bag, DIR/sensors.yaml, DIR/ground_truth.yaml, DIR/ground_truth.tum.\n";

struct SimulateOptions {
  std::string scenario_file, out_dir;
  int random_sensors = 0, people = 4;
  uint64_t seed = 1;
  double robot_rate = 0, sensor_rate = 0, guess_xy = 1.0, guess_yaw = 10.0, dropout = -1.0;
  bool redraw_guesses = false, perfect = false, no_people = false, no_guess = false;
  bool hard_views = false;
};

/** Returns false after printing why (or the usage for --help, with \a exit_code 0). */
bool parseSimulateArgs(int argc, char** argv, SimulateOptions& o, int& exit_code) {
  const auto option = [&o](const std::string& a, args::ArgReader& r) {
    if (a == "--scenario") {
      o.scenario_file = r.value();
    } else if (a == "--out") {
      o.out_dir = r.value();
    } else if (a == "--seed") {
      o.seed = static_cast<uint64_t>(r.integer(0, std::numeric_limits<int32_t>::max()));
    } else if (a == "--random-building") {
      o.random_sensors = static_cast<int>(r.integer(1, 1000));
    } else if (a == "--people") {
      o.people = static_cast<int>(r.integer(0, 1000));
    } else if (a == "--robot-rate") {
      o.robot_rate = r.real(0.1, 1000.0);
    } else if (a == "--sensor-rate") {
      o.sensor_rate = r.real(0.1, 1000.0);
    } else if (a == "--dropout") {
      o.dropout = r.real(0.0, 1.0);
    } else if (a == "--perfect") {
      o.perfect = true;
    } else if (a == "--no-people") {
      o.no_people = true;
    } else if (a == "--no-guess") {
      o.no_guess = true;
    } else if (a == "--hard-views") {
      o.hard_views = true;
    } else if (a == "--guess-error") {
      std::tie(o.guess_xy, o.guess_yaw) =
          args::parsePair(a, r.value(), "M,DEG", 1e-6, 100.0, 1e-6, 180.0);
      o.redraw_guesses = true;
    } else {
      args::unknownOption(a);
    }
  };
  const auto check = [&o] {
    if (o.out_dir.empty() || (o.scenario_file.empty() == (o.random_sensors <= 0)))
      throw args::ArgError("--out and one of --scenario or --random-building are required");
    if (o.hard_views && o.random_sensors <= 0)
      throw args::ArgError("--hard-views is for --random-building (a scenario file sets its views)");
    if (o.no_guess && o.redraw_guesses)
      throw args::ArgError("--no-guess and --guess-error contradict each other");
  };
  const args::Parsed p =
      args::parseCommandLine(argc, argv, "mapshare_simulate", kUsage, option, check);
  exit_code = p == args::Parsed::kHelp ? EXIT_SUCCESS : EXIT_FAILURE;
  return p == args::Parsed::kOk;
}

/** The scenario with the command line's overrides. Throws on a bad scenario file. */
ScenarioConfig buildScenario(const SimulateOptions& o) {
  ScenarioConfig cfg;
  if (!o.scenario_file.empty()) {
    cfg = loadScenarioYaml(o.scenario_file);
  } else {
    RandomBuildingParams p;
    p.sensors = o.random_sensors;
    p.people = o.people;
    p.guess_error_xy = o.guess_xy;
    p.guess_error_yaw_deg = o.guess_yaw;
    p.hard_views = o.hard_views;
    cfg = generateRandomBuilding(p, o.seed);
  }
  if (o.no_guess)
    for (auto& s : cfg.sensors) s.config.has_initial_pose = false;
  if (o.redraw_guesses && !o.scenario_file.empty()) {
    std::mt19937_64 rng(o.seed * 31337ULL + 7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (auto& s : cfg.sensors) {
      const double r = o.guess_xy * u(rng), a = 2 * kPi * u(rng);
      s.config.has_initial_pose = true;
      s.config.initial_pose = {s.actual.x + r * std::cos(a), s.actual.y + r * std::sin(a),
                               wrapAngle(s.actual.yaw + deg2rad(o.guess_yaw) * (2 * u(rng) - 1))};
      s.config.sigma_xy = o.guess_xy;
      s.config.sigma_yaw = deg2rad(o.guess_yaw);
    }
  }
  if (o.robot_rate > 0) cfg.robot.laser.rate = o.robot_rate;
  if (o.dropout >= 0) {
    cfg.robot.laser.spec.dropout = o.dropout;
    for (auto& s : cfg.sensors) s.laser.spec.dropout = o.dropout;
  }
  if (o.sensor_rate > 0)
    for (auto& s : cfg.sensors) s.laser.rate = o.sensor_rate;
  if (o.perfect) {  // exact odometry and noiseless ranges: what the SLAM itself adds
    cfg.robot.odometry.trans_pct = cfg.robot.odometry.rot_deg_per_m = 0.0;
    cfg.robot.odometry.noise_xy = cfg.robot.odometry.noise_yaw_deg = 0.0;
    cfg.robot.laser.spec.noise_sigma = 0.0;
    for (auto& s : cfg.sensors) s.laser.spec.noise_sigma = 0.0;
  }
  if (o.no_people) cfg.people.clear();
  return cfg;
}


/** Simulates into \a bag (the layout of a real Pioneer + Hokuyo recording); returns the
 * ground-truth trajectory. */
std::vector<TimedPose> simulateIntoBag(const ScenarioConfig& cfg, uint64_t seed, rosbag::Bag& bag,
                                       SimulationStats& st) {
  const double base = ros_conv::kSimTimeBase;
  writeTf(bag, bag_layout::kTfStaticTopic, ros::Time(base), bag_layout::kBaseFrame,
          bag_layout::kLaserFrame, cfg.robot.laser_pose);
  std::vector<TimedPose> truth;
  st = simulate(cfg, seed, [&](const ScenarioEvent& ev) {
    const ros::Time stamp(base + ev.t);
    switch (ev.type) {
      case ScenarioEvent::kOdometry:
        writeTf(bag, bag_layout::kTfTopic, stamp, bag_layout::kOdomFrame, bag_layout::kBaseFrame,
                ev.pose);
        break;
      case ScenarioEvent::kRobotScan:
        bag.write(bag_layout::kScanTopic, stamp,
                  ros_conv::toROS(*ev.scan, bag_layout::kLaserFrame, stamp));
        break;
      case ScenarioEvent::kSensorScan: {
        const SensorConfig& sc = cfg.sensors[ev.sensor_index].config;
        // Received at ev.t, stamped by the sensor's own clock (clock_offset).
        bag.write("/" + stripLeadingSlash(sc.scan_topic), stamp,
                  ros_conv::toROS(*ev.scan, sc.frame, ros::Time(base + ev.scan->stamp)));
        break;
      }
      case ScenarioEvent::kGroundTruth: {
        geometry_msgs::PoseStamped p;
        p.header.stamp = stamp;
        p.header.frame_id = bag_layout::kMapFrame;
        p.pose = ros_conv::toPoseMsg(ev.pose);
        bag.write(bag_layout::kGroundTruthTopic, stamp, p);
        truth.push_back({base + ev.t, ev.pose});
        break;
      }
    }
  });
  return truth;
}

}  // namespace

int runSimulateTool(int argc, char** argv) {
  SimulateOptions o;
  int exit_code = EXIT_FAILURE;
  if (!parseSimulateArgs(argc, argv, o, exit_code)) return exit_code;
  ScenarioConfig cfg;
  try {
    cfg = buildScenario(o);
    args::ensureWritableDir(o.out_dir);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  const std::string bag_path = o.out_dir + "/scenario.bag";
  const std::string tmp_bag = bag_path + ".part";
  SimulationStats st;
  try {
    rosbag::Bag bag(tmp_bag, rosbag::bagmode::Write);
    bag.setCompression(rosbag::compression::LZ4);
    const std::vector<TimedPose> truth = simulateIntoBag(cfg, o.seed, bag, st);
    bag.close();
    if (std::rename(tmp_bag.c_str(), bag_path.c_str()) != 0)
      throw std::runtime_error("cannot rename " + tmp_bag + ": " + std::strerror(errno));
    writeScenarioSidecars(cfg, o.out_dir);
    writeFileAtomic(o.out_dir + "/ground_truth.tum", toTum(truth));
  } catch (const std::exception& e) {
    std::remove(tmp_bag.c_str());
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  std::printf(
      "scenario '%s' seed %llu: %.1f s, robot path %.1f m, %zu robot scans, %zu sensor scans, "
      "%zu sensors, %zu people -> %s\n",
      cfg.name.c_str(), static_cast<unsigned long long>(o.seed), st.duration,
      st.robot_path_length, st.robot_scans, st.sensor_scans, cfg.sensors.size(),
      cfg.people.size(), bag_path.c_str());
  return EXIT_SUCCESS;
}

}  // namespace ispace_mapshare
