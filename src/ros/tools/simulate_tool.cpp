#include "ispace_mapshare/ros/tools/simulate_tool.h"

#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <sys/stat.h>
#include <tf2_msgs/TFMessage.h>

#include <cerrno>
#include <cstdio>
#include <fstream>
#include <cstdlib>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <tuple>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include "ispace_mapshare/sim/log_world.h"
#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/io/map_io.h"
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
    "usage: mapshare_simulate (--scenario FILE | --random-building N_SENSORS | --from-log DIR)\n"
    "                         --out DIR [options]\n"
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
    "Fixed sensors in a real building (--from-log DIR: a folder mapshare_import wrote from a\n"
    "corrected log, its log.bag and ground_truth.tum): the building's structure from the log's\n"
    "scans at the corrected trajectory, URG-04LX sensors mounted on its walls facing open space,\n"
    "their scans ray-cast at the log's times with the robot's body in view; the robot keeps its\n"
    "real scans and the imported odometry. Also writes DIR/world.pgm + world.yaml (map_server).\n"
    "  --sensors N          how many sensors to mount (default 6)\n"
    "  --sensor-pose X,Y,YAW_DEG  a sensor at this pose (map frame), instead of mounting them;\n"
    "                       repeat it for each sensor\n"
    "Writes DIR/scenario.bag, DIR/sensors.yaml, DIR/ground_truth.yaml, DIR/ground_truth.tum.\n";

struct SimulateOptions {
  std::string scenario_file, out_dir, from_log;
  int random_sensors = 0, people = 4, log_sensors = 6;
  std::vector<Pose2> sensor_poses;  ///< --sensor-pose (--from-log)
  bool people_given = false, log_sensors_given = false;
  uint64_t seed = 1;
  double robot_rate = 0, sensor_rate = 0, guess_xy = 1.0, guess_yaw = 10.0, dropout = -1.0;
  bool redraw_guesses = false, perfect = false, no_people = false, no_guess = false;
  bool hard_views = false;
};

/** "X,Y,YAW_DEG" of --sensor-pose. Throws args::ArgError naming the option. */
Pose2 parseSensorPose(const std::string& option, const std::string& v) {
  std::vector<std::string> f(1);
  for (char ch : v)
    if (ch == ',')
      f.emplace_back();
    else
      f.back().push_back(ch);
  if (f.size() != 3) throw args::ArgError(option + " '" + v + "' must be X,Y,YAW_DEG");
  return {args::parseReal(option, f[0], -1e5, 1e5), args::parseReal(option, f[1], -1e5, 1e5),
          wrapAngle(deg2rad(args::parseReal(option, f[2], -360.0, 360.0)))};
}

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
      o.people_given = true;
    } else if (a == "--from-log") {
      o.from_log = r.value();
    } else if (a == "--sensors") {
      o.log_sensors = static_cast<int>(r.integer(1, 100));
      o.log_sensors_given = true;
    } else if (a == "--sensor-pose") {
      o.sensor_poses.push_back(parseSensorPose(a, r.value()));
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
    const int sources = !o.scenario_file.empty() + (o.random_sensors > 0) + !o.from_log.empty();
    if (o.out_dir.empty() || sources != 1)
      throw args::ArgError(
          "--out and one of --scenario, --random-building or --from-log are required");
    if (o.from_log.empty() && (o.log_sensors_given || !o.sensor_poses.empty()))
      throw args::ArgError("--sensors and --sensor-pose are for --from-log");
    if (!o.from_log.empty() && (o.people_given || o.hard_views || o.robot_rate > 0))
      throw args::ArgError(
          "--people, --hard-views and --robot-rate are not for --from-log (the robot's scans are "
          "the log's own)");
    if (o.log_sensors_given && !o.sensor_poses.empty())
      throw args::ArgError("--sensors and --sensor-pose contradict each other");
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

/** Initial guesses drawn (per seed) up to \a xy m and \a yaw_deg deg off the actual poses, with
 * those as their sigmas. */
void drawGuesses(ScenarioConfig& cfg, double xy, double yaw_deg, uint64_t seed) {
  std::mt19937_64 rng(seed * 31337ULL + 7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (auto& s : cfg.sensors) {
    const double r = xy * u(rng), a = 2 * kPi * u(rng);
    s.config.has_initial_pose = true;
    s.config.initial_pose = {s.actual.x + r * std::cos(a), s.actual.y + r * std::sin(a),
                             wrapAngle(s.actual.yaw + deg2rad(yaw_deg) * (2 * u(rng) - 1))};
    s.config.sigma_xy = xy;
    s.config.sigma_yaw = deg2rad(yaw_deg);
  }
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
  if (o.redraw_guesses && !o.scenario_file.empty()) drawGuesses(cfg, o.guess_xy, o.guess_yaw, o.seed);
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


/** A corrected log with fixed sensors in its building (--from-log). */
struct LogScenario {
  ScenarioConfig cfg;             ///< the world from the log, the sensors; no robot tour
  std::vector<TimedPose> truth;   ///< the corrected trajectory (base_link, map frame)
  GridMap world_map;              ///< the structure (structureMap()), also world.pgm
  std::vector<WallMount> mounts;  ///< when the sensors were mounted automatically
  std::vector<double> conditioning;  ///< each sensor's viewConditioning()
};

/** Below it a sensor's static view is labelled "degenerate" in ground_truth.yaml (its returns'
 * normals nearly all parallel: it sees parallel walls only). */
constexpr double kDegenerateConditioning = 0.02;

/** Reads DIR (mapshare_import's output), builds its world and mounts the sensors. Throws. */
LogScenario buildFromLog(const SimulateOptions& o) {
  LogScenario ls;
  const std::string tum = o.from_log + "/ground_truth.tum", bag_path = o.from_log + "/log.bag";
  if (!std::ifstream(tum))
    throw std::runtime_error("no " + tum +
                             ": --from-log takes the folder mapshare_import wrote from a "
                             "corrected log (its ground truth places the sensors)");
  ls.truth = loadTum(tum);
  if (ls.truth.size() < 2)
    throw ConfigError(tum, "trajectory",
                      "fewer than 2 poses: --from-log needs a corrected log's ground truth");
  rosbag::Bag in(bag_path, rosbag::bagmode::Read);
  Pose2 mount;
  bool has_mount = false;
  for (const rosbag::MessageInstance& m :
       rosbag::View(in, rosbag::TopicQuery(bag_layout::kTfStaticTopic)))
    if (const auto tf = m.instantiate<tf2_msgs::TFMessage>())
      for (const auto& t : tf->transforms)
        if (stripLeadingSlash(t.child_frame_id) == bag_layout::kLaserFrame)
          has_mount = ros_conv::fromTransformMsg(t.transform, mount);
  if (!has_mount)
    throw std::runtime_error(bag_path + ": no " + bag_layout::kBaseFrame + " -> " +
                             bag_layout::kLaserFrame + " on " + bag_layout::kTfStaticTopic);
  std::vector<Pose2> poses;
  std::vector<LaserScan2D> scans;
  for (const rosbag::MessageInstance& m :
       rosbag::View(in, rosbag::TopicQuery(bag_layout::kScanTopic)))
    if (const auto msg = m.instantiate<sensor_msgs::LaserScan>()) {
      const LaserScan2D scan = ros_conv::fromROS(*msg);
      if (scan.stamp < ls.truth.front().first || scan.stamp > ls.truth.back().first) continue;
      poses.push_back(interpolatePose(ls.truth, scan.stamp).compose(mount));
      scans.push_back(scan);
    }
  if (scans.empty())
    throw std::runtime_error(bag_path + ": no scan on " + bag_layout::kScanTopic +
                             " within the ground truth's time span");
  const LogOccupancyParams occ;
  std::vector<int> hits;
  ls.world_map = structureMap(occupancyFromScans(poses, scans, occ, &hits), hits, occ);
  addStructureCells(ls.cfg.world, ls.world_map);
  const LaserConfig urg = defaultFixedLaser();
  std::vector<Pose2> sensor_poses = o.sensor_poses;
  if (sensor_poses.empty()) {
    std::vector<Pose2> path;
    for (const auto& tp : ls.truth) path.push_back(tp.second);
    WallMountParams wp;
    wp.sensors = o.log_sensors;
    ls.mounts = mountSensorsOnWalls(ls.cfg.world, ls.world_map, path, urg.spec, wp, o.seed);
    for (const WallMount& m : ls.mounts) sensor_poses.push_back(m.pose);
    if (static_cast<int>(ls.mounts.size()) < o.log_sensors)
      std::cerr << "mapshare_simulate: warning: only " << ls.mounts.size() << " of "
                << o.log_sensors << " sensors found a wall the robot's path passes in view of\n";
  }
  for (size_t k = 0; k < sensor_poses.size(); ++k) {
    FixedSensorConfig f;
    f.laser = urg;
    if (o.sensor_rate > 0) f.laser.rate = o.sensor_rate;
    if (o.dropout >= 0) f.laser.spec.dropout = o.dropout;
    if (o.perfect) f.laser.spec.noise_sigma = 0.0;
    f.actual = sensor_poses[k];
    SensorConfig& sc = f.config;
    sc.id = static_cast<int>(k);
    sc.frame = "sensor_" + std::to_string(k);
    sc.scan_topic = "/" + sc.frame + "/scan";
    sc.monitoring_range = 5.0;
    ls.conditioning.push_back(
        viewConditioning(simulateScan(ls.cfg.world, f.actual, f.laser.spec, nullptr), f.actual));
    if (ls.conditioning.back() < kDegenerateConditioning) f.view = "degenerate";
    ls.cfg.sensors.push_back(f);
  }
  std::string dir = o.from_log;  // its last component names the scenario
  while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
  ls.cfg.name = dir.substr(dir.find_last_of('/') + 1);
  if (!o.no_guess) drawGuesses(ls.cfg, o.guess_xy, o.guess_yaw, o.seed);
  return ls;
}

/** --from-log: the log's own messages, the fixed sensors' scans and the ground truth into
 * \a bag. Returns the number of sensor scans. */
size_t simulateLogIntoBag(const SimulateOptions& o, const LogScenario& ls, rosbag::Bag& bag) {
  rosbag::Bag in(o.from_log + "/log.bag", rosbag::bagmode::Read);
  for (const rosbag::MessageInstance& m : rosbag::View(in))
    bag.write(m.getTopic(), m.getTime(), m, m.getConnectionHeader());
  for (const auto& [t, pose] : ls.truth) {
    geometry_msgs::PoseStamped p;
    p.header.stamp = ros::Time(t);
    p.header.frame_id = bag_layout::kMapFrame;
    p.pose = ros_conv::toPoseMsg(pose);
    bag.write(bag_layout::kGroundTruthTopic, p.header.stamp, p);
  }
  const auto& sensors = ls.cfg.sensors;
  return simulateFixedSensors(
      ls.cfg.world, sensors, ls.truth, RobotFootprint::pioneer3dx(), ls.truth.front().first,
      ls.truth.back().first, o.seed, [&](int k, const LaserScan2D& scan) {
        const SensorConfig& sc = sensors[static_cast<size_t>(k)].config;
        // Received when taken, stamped by the sensor's own clock.
        const ros::Time received(scan.stamp - sensors[static_cast<size_t>(k)].clock_offset);
        bag.write("/" + stripLeadingSlash(sc.scan_topic), received,
                  ros_conv::toROS(scan, sc.frame, ros::Time(scan.stamp)));
      });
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

int runFromLog(const SimulateOptions& o) {
  try {
    args::ensureWritableDir(o.out_dir);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  const std::string bag_path = o.out_dir + "/scenario.bag", tmp_bag = bag_path + ".part";
  LogScenario ls;
  size_t scans = 0;
  try {
    ls = buildFromLog(o);
    rosbag::Bag bag(tmp_bag, rosbag::bagmode::Write);
    bag.setCompression(rosbag::compression::LZ4);
    scans = simulateLogIntoBag(o, ls, bag);
    bag.close();
    if (std::rename(tmp_bag.c_str(), bag_path.c_str()) != 0)
      throw std::runtime_error("cannot rename " + tmp_bag + ": " + std::strerror(errno));
    writeScenarioSidecars(ls.cfg, o.out_dir);
    writeFileAtomic(o.out_dir + "/ground_truth.tum", toTum(ls.truth));
    saveMapServerMap(ls.world_map, o.out_dir + "/world");
  } catch (const std::exception& e) {
    std::remove(tmp_bag.c_str());
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  std::printf("%s seed %llu: %.1f s, %zu fixed sensors, %zu sensor scans -> %s\n",
              ls.cfg.name.c_str(), static_cast<unsigned long long>(o.seed),
              ls.truth.back().first - ls.truth.front().first, ls.cfg.sensors.size(), scans,
              bag_path.c_str());
  for (size_t k = 0; k < ls.cfg.sensors.size(); ++k) {
    const FixedSensorConfig& f = ls.cfg.sensors[k];
    std::printf("  sensor %d at %.2f %.2f %.1f deg, view conditioning %.3f%s\n", f.config.id,
                f.actual.x, f.actual.y, rad2deg(f.actual.yaw), ls.conditioning[k],
                f.view.empty() ? "" : (" (" + f.view + " view)").c_str());
  }
  return EXIT_SUCCESS;
}

}  // namespace

int runSimulateTool(int argc, char** argv) {
  SimulateOptions o;
  int exit_code = EXIT_FAILURE;
  if (!parseSimulateArgs(argc, argv, o, exit_code)) return exit_code;
  if (!o.from_log.empty()) return runFromLog(o);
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
