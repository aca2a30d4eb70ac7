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
#include <random>
#include <sstream>
#include <string>

#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/ros/bag_layout.h"
#include "ispace_mapshare/ros/conversions.h"

namespace ispace_mapshare {

namespace {

const char* kUsage =
    "usage: mapshare_simulate (--scenario FILE | --random-building N_SENSORS) --out DIR [options]\n"
    "  --seed N             random seed (default 1); the same seed gives the same bag\n"
    "  --robot-rate HZ      override the robot laser rate\n"
    "  --sensor-rate HZ     override every fixed sensor's rate\n"
    "  --people N           random building: number of people (default 4)\n"
    "  --dropout P          every laser returns NaN for a fraction P of its beams\n"
    "  --guess-error M,DEG  initial guesses drawn (per seed) up to M metres and DEG degrees off "
    "the\n"
    "                       actual poses (random buildings: default 1.0,10; scenarios: as "
    "written)\n"
    "Writes DIR/scenario.bag, DIR/sensors.yaml, DIR/ground_truth.yaml, DIR/ground_truth.tum.\n";

bool parseDouble(const char* s, double& out) {
  char* end = nullptr;
  out = std::strtod(s, &end);
  return end && *end == '\0' && std::isfinite(out);
}

}  // namespace

int runSimulateTool(int argc, char** argv) {
  std::string scenario_file, out_dir;
  int random_sensors = 0, people = 4;
  uint64_t seed = 1;
  double robot_rate = 0, sensor_rate = 0, guess_xy = 1.0, guess_yaw = 10.0;
  bool redraw_guesses = false;
  double dropout = -1.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::cerr << "mapshare_simulate: " << a << " needs a value\n" << kUsage;
        std::exit(EXIT_FAILURE);
      }
      return argv[++i];
    };
    double v;
    if (a == "--scenario")
      scenario_file = next();
    else if (a == "--out")
      out_dir = next();
    else if (a == "--seed")
      seed = std::strtoull(next(), nullptr, 10);
    else if (a == "--random-building")
      random_sensors = std::atoi(next());
    else if (a == "--people")
      people = std::atoi(next());
    else if (a == "--robot-rate" && parseDouble(next(), v) && v > 0)
      robot_rate = v;
    else if (a == "--sensor-rate" && parseDouble(next(), v) && v > 0)
      sensor_rate = v;
    else if (a == "--dropout" && parseDouble(next(), v) && v >= 0 && v <= 1)
      dropout = v;
    else if (a == "--guess-error") {
      const std::string s = next();
      redraw_guesses = true;
      if (std::sscanf(s.c_str(), "%lf,%lf", &guess_xy, &guess_yaw) != 2 || guess_xy <= 0 ||
          guess_yaw <= 0) {
        std::cerr << "mapshare_simulate: --guess-error wants M,DEG, got '" << s << "'\n";
        return EXIT_FAILURE;
      }
    } else if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      return EXIT_SUCCESS;
    } else {
      std::cerr << "mapshare_simulate: bad argument '" << a << "'\n" << kUsage;
      return EXIT_FAILURE;
    }
  }
  if (out_dir.empty() || (scenario_file.empty() == (random_sensors <= 0))) {
    std::cerr << kUsage;
    return EXIT_FAILURE;
  }
  ScenarioConfig cfg;
  try {
    if (!scenario_file.empty()) {
      cfg = loadScenarioYaml(scenario_file);
    } else {
      RandomBuildingParams p;
      p.sensors = random_sensors;
      p.people = people;
      p.guess_error_xy = guess_xy;
      p.guess_error_yaw_deg = guess_yaw;
      cfg = generateRandomBuilding(p, seed);
    }
  } catch (const std::exception& e) {
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  if (redraw_guesses && !scenario_file.empty()) {
    std::mt19937_64 rng(seed * 31337ULL + 7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (auto& s : cfg.sensors) {
      const double r = guess_xy * u(rng), a = 2 * kPi * u(rng);
      s.config.has_initial_pose = true;
      s.config.initial_pose = {s.actual.x + r * std::cos(a), s.actual.y + r * std::sin(a),
                               wrapAngle(s.actual.yaw + deg2rad(guess_yaw) * (2 * u(rng) - 1))};
      s.config.sigma_xy = guess_xy;
      s.config.sigma_yaw = deg2rad(guess_yaw);
    }
  }
  if (robot_rate > 0) cfg.robot.laser.rate = robot_rate;
  if (dropout >= 0) {
    cfg.robot.laser.spec.dropout = dropout;
    for (auto& s : cfg.sensors) s.laser.spec.dropout = dropout;
  }
  if (sensor_rate > 0)
    for (auto& s : cfg.sensors) s.laser.rate = sensor_rate;

  ::mkdir(out_dir.c_str(), 0755);
  const std::string bag_path = out_dir + "/scenario.bag";
  const std::string tmp_bag = bag_path + ".part";
  std::ostringstream tum;
  tum << std::fixed << std::setprecision(6);
  SimulationStats st;
  try {
    rosbag::Bag bag(tmp_bag, rosbag::bagmode::Write);
    bag.setCompression(rosbag::compression::LZ4);
    const double base = ros_conv::kSimTimeBase;
    {
      tf2_msgs::TFMessage tfs;
      geometry_msgs::TransformStamped t;
      t.header.stamp = ros::Time(base);
      t.header.frame_id = bag_layout::kBaseFrame;
      t.child_frame_id = bag_layout::kLaserFrame;
      t.transform = ros_conv::toTransformMsg(cfg.robot.laser_pose);
      tfs.transforms.push_back(t);
      bag.write(bag_layout::kTfStaticTopic, ros::Time(base), tfs);
    }
    st = simulate(cfg, seed, [&](const ScenarioEvent& ev) {
      const ros::Time stamp(base + ev.t);
      switch (ev.type) {
        case ScenarioEvent::kOdometry: {
          tf2_msgs::TFMessage m;
          geometry_msgs::TransformStamped t;
          t.header.stamp = stamp;
          t.header.frame_id = bag_layout::kOdomFrame;
          t.child_frame_id = bag_layout::kBaseFrame;
          t.transform = ros_conv::toTransformMsg(ev.pose);
          m.transforms.push_back(t);
          bag.write(bag_layout::kTfTopic, stamp, m);
          break;
        }
        case ScenarioEvent::kRobotScan:
          bag.write(bag_layout::kScanTopic, stamp,
                    ros_conv::toROS(*ev.scan, bag_layout::kLaserFrame, stamp));
          break;
        case ScenarioEvent::kSensorScan: {
          const SensorConfig& sc = cfg.sensors[ev.sensor_index].config;
          std::string topic = sc.scan_topic;
          if (topic.empty() || topic[0] != '/') topic = "/" + topic;
          bag.write(topic, stamp, ros_conv::toROS(*ev.scan, sc.frame, stamp));
          break;
        }
        case ScenarioEvent::kGroundTruth: {
          geometry_msgs::PoseStamped p;
          p.header.stamp = stamp;
          p.header.frame_id = bag_layout::kMapFrame;
          p.pose = ros_conv::toPoseMsg(ev.pose);
          bag.write(bag_layout::kGroundTruthTopic, stamp, p);
          tum << base + ev.t << " " << ev.pose.x << " " << ev.pose.y << " 0 0 0 "
              << std::sin(0.5 * ev.pose.yaw) << " " << std::cos(0.5 * ev.pose.yaw) << "\n";
          break;
        }
      }
    });
    bag.close();
    if (std::rename(tmp_bag.c_str(), bag_path.c_str()) != 0)
      throw std::runtime_error("cannot rename " + tmp_bag + ": " + std::strerror(errno));
    writeScenarioSidecars(cfg, out_dir);
    writeFileAtomic(out_dir + "/ground_truth.tum", tum.str());
  } catch (const std::exception& e) {
    std::remove(tmp_bag.c_str());
    std::cerr << "mapshare_simulate: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  std::printf(
      "scenario '%s' seed %llu: %.1f s, robot path %.1f m, %zu robot scans, %zu sensor scans, "
      "%zu sensors, %zu people -> %s\n",
      cfg.name.c_str(), static_cast<unsigned long long>(seed), st.duration, st.robot_path_length,
      st.robot_scans, st.sensor_scans, cfg.sensors.size(), cfg.people.size(), bag_path.c_str());
  return EXIT_SUCCESS;
}

}  // namespace ispace_mapshare
