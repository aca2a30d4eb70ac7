#include "ispace_mapshare/ros/tools/replay_tool.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <sys/stat.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <deque>
#include <iostream>
#include <map>

#include "ispace_mapshare/eval/evaluation.h"
#include "ispace_mapshare/io/map_io.h"
#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/slam/slam_engine.h"
#include "ispace_mapshare/ros/conversions.h"

namespace ispace_mapshare {

namespace {
const char* kUsage =
    "usage: mapshare_replay --bag B --sensors S.yaml --out DIR [options]\n"
    "  --ground-truth G.yaml            actual sensor poses (errors in the report)\n"
    "  --ground-truth-trajectory T.tum  robot ground truth (ATE in the report)\n"
    "  --mode proposed|count_only|none  the paper's three systems (default proposed)\n"
    "  --particles N                    RBPF particles (default: the ini's sampleSize)\n"
    "  --seed K                         random seed (default 1): same seed, same result\n"
    "  --config slam.ini                MRPT RBPF ini (default: the package's)\n"
    "  --scan-topic T                   robot LaserScan topic (default /scan)\n"
    "  --odom-frame F --base-frame F    TF frames (default odom, base_link)\n"
    "  --max-range M                    robot laser range used (default 5.0 m)\n"
    "  --no-figures                     skip the PNG figures\n"
    "  --quiet                          no progress output\n"
    "A bag without sensors (or --sensors with an empty list) just runs SLAM.\n";

std::string stripSlash(const std::string& s) { return !s.empty() && s[0] == '/' ? s.substr(1) : s; }

struct Progress {
  bool tty = ::isatty(1);
  bool quiet = false;
  double last_print = -1;
  void update(double frac, double scans_per_s, double eta, bool force = false) {
    if (quiet) return;
    const auto now =
        std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    if (!force && now - last_print < (tty ? 0.2 : 5.0)) return;
    last_print = now;
    if (tty) {
      const int w = 30, f = static_cast<int>(frac * w);
      std::printf("\r[%s%s] %5.1f%%  %6.1f scans/s  ETA %4.0f s ", std::string(f, '#').c_str(),
                  std::string(w - f, '.').c_str(), 100 * frac, scans_per_s, eta);
      if (force) std::printf("\n");
    } else {
      std::printf("progress %.1f%% %.1f scans/s ETA %.0f s\n", 100 * frac, scans_per_s, eta);
    }
    std::fflush(stdout);
  }
};
}  // namespace

bool parseReplayArgs(int argc, char** argv, ReplayOptions& o) {
  o.ini = std::string(ISPACE_MAPSHARE_SHARE_DIR) + "/config/slam_pioneer_hokuyo.ini";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&](std::string& dst) {
      if (i + 1 >= argc) {
        std::cerr << "mapshare_replay: " << a << " needs a value\n";
        return false;
      }
      dst = argv[++i];
      return true;
    };
    std::string v;
    if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      std::exit(EXIT_SUCCESS);
    } else if (a == "--bag") {
      if (!next(o.bag)) return false;
    } else if (a == "--sensors") {
      if (!next(o.sensors_yaml)) return false;
    } else if (a == "--ground-truth") {
      if (!next(o.ground_truth)) return false;
    } else if (a == "--ground-truth-trajectory") {
      if (!next(o.ground_truth_tum)) return false;
    } else if (a == "--config") {
      if (!next(o.ini)) return false;
    } else if (a == "--out") {
      if (!next(o.out_dir)) return false;
    } else if (a == "--scan-topic") {
      if (!next(o.scan_topic)) return false;
    } else if (a == "--odom-frame") {
      if (!next(o.odom_frame)) return false;
    } else if (a == "--base-frame") {
      if (!next(o.base_frame)) return false;
    } else if (a == "--mode") {
      if (!next(v)) return false;
      if (!parseMapSharingMode(v, o.mode)) {
        std::cerr << "mapshare_replay: --mode '" << v << "' must be proposed, count_only or none\n";
        return false;
      }
    } else if (a == "--particles") {
      if (!next(v)) return false;
      o.particles = std::atoi(v.c_str());
      if (o.particles < 1) {
        std::cerr << "mapshare_replay: --particles '" << v << "' must be >= 1\n";
        return false;
      }
    } else if (a == "--seed") {
      if (!next(v)) return false;
      o.seed = std::strtoull(v.c_str(), nullptr, 10);
    } else if (a == "--max-range") {
      if (!next(v)) return false;
      o.robot_max_range = std::atof(v.c_str());
      if (!(o.robot_max_range > 0)) {
        std::cerr << "mapshare_replay: --max-range '" << v << "' must be > 0\n";
        return false;
      }
    } else if (a == "--no-figures")
      o.figures = false;
    else if (a == "--quiet")
      o.quiet = true;
    else {
      std::cerr << "mapshare_replay: unknown argument '" << a << "'\n" << kUsage;
      return false;
    }
  }
  if (o.bag.empty() || o.out_dir.empty()) {
    std::cerr << "mapshare_replay: --bag and --out are required\n" << kUsage;
    return false;
  }
  return true;
}

int runReplay(const ReplayOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  std::vector<SensorConfig> sensors;
  std::map<int, Pose2> truth;
  std::vector<TimedPose> truth_traj;
  try {
    if (!o.sensors_yaml.empty()) sensors = loadSensorsYaml(o.sensors_yaml);
    if (!o.ground_truth.empty()) truth = loadGroundTruthSensors(o.ground_truth);
    if (!o.ground_truth_tum.empty()) truth_traj = loadTum(o.ground_truth_tum);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  ::mkdir(o.out_dir.c_str(), 0755);

  SlamEngineParams sp;
  sp.ini_file = o.ini;
  sp.particles = o.particles;
  sp.seed = o.seed;
  sp.robot_max_range = o.robot_max_range;
  sp.distributed_sensor_term = o.mode != MapSharingMode::kNone;
  MapSharingParams mp;
  mp.mode = o.mode;
  mp.filter.seed = o.seed;
  std::unique_ptr<SlamEngine> slam;
  try {
    slam = std::make_unique<SlamEngine>(sp);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  MapSharing sharing(sensors, mp);
  std::map<std::string, size_t> sensor_by_topic;
  for (size_t i = 0; i < sensors.size(); ++i) {
    std::string t = sensors[i].scan_topic;
    if (t.empty() || t[0] != '/') t = "/" + t;
    sensor_by_topic[t] = i;
  }

  rosbag::Bag bag;
  try {
    bag.open(o.bag, rosbag::bagmode::Read);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: cannot open bag '" << o.bag << "': " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  rosbag::View view(bag);
  const double bag_begin = view.getBeginTime().toSec(), bag_end = view.getEndTime().toSec();
  const std::string odom_frame = stripSlash(o.odom_frame), base_frame = stripSlash(o.base_frame);

  std::deque<std::pair<double, Pose2>> odom;  // recent odom -> base_link
  bool have_laser = false;
  Pose2 laser_on_base;
  std::string laser_frame;
  std::deque<sensor_msgs::LaserScan::ConstPtr> pending;
  ReplayTiming timing;
  size_t bad_scans = 0, no_tf = 0, unknown_frame = 0, processed = 0;
  Progress progress;
  progress.quiet = o.quiet;
  const auto t_loop = std::chrono::steady_clock::now();

  auto odomAt = [&](double t, Pose2& out) {
    if (odom.empty() || t < odom.front().first - 1e-6) return false;
    for (size_t k = 1; k < odom.size(); ++k) {
      if (odom[k].first < t) continue;
      const auto& a = odom[k - 1];
      const auto& b = odom[k];
      const double u = b.first > a.first ? (t - a.first) / (b.first - a.first) : 0.0;
      out = {a.second.x + u * (b.second.x - a.second.x), a.second.y + u * (b.second.y - a.second.y),
             wrapAngle(a.second.yaw + u * wrapAngle(b.second.yaw - a.second.yaw))};
      return true;
    }
    if (t - odom.back().first > 0.1) return false;  // no odometry that recent
    out = odom.back().second;
    return true;
  };

  auto processRobotScan = [&](const sensor_msgs::LaserScan& m, bool final_flush) {
    const LaserScan2D scan = ros_conv::fromROS(m);
    const ScanError err = validateScan(scan);
    if (err != ScanError::kOk) {
      if (bad_scans++ < 5)
        std::cerr << "mapshare_replay: dropping robot scan at " << scan.stamp << ": "
                  << toString(err) << "\n";
      return true;
    }
    if (!have_laser || stripSlash(m.header.frame_id) != laser_frame) {
      if (unknown_frame++ < 5)
        std::cerr << "mapshare_replay: no " << base_frame << " -> '" << m.header.frame_id
                  << "' transform on /tf_static yet; dropping the scan\n";
      return true;
    }
    Pose2 od;
    if (!odomAt(scan.stamp, od)) {
      if (!final_flush) return false;  // wait for newer odometry
      if (no_tf++ < 5)
        std::cerr << "mapshare_replay: no odometry at " << scan.stamp << "; dropping the scan\n";
      return true;
    }
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<SharedSensor> in_range = sharing.sensorsForSlam(slam->currentPose());
    slam->processScan(scan, od, laser_on_base, in_range);
    sharing.onRobotScan(scan.stamp, slam->currentPose(),
                        scanToPoints(scan, laser_on_base, o.robot_max_range));
    timing.scan_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ++processed;
    return true;
  };

  for (const rosbag::MessageInstance& msg : view) {
    const std::string& topic = msg.getTopic();
    if (topic == o.tf_topic || topic == o.tf_static_topic) {
      const auto tf = msg.instantiate<tf2_msgs::TFMessage>();
      if (!tf) continue;
      for (const auto& t : tf->transforms) {
        Pose2 p;
        if (!ros_conv::fromTransformMsg(t.transform, p)) continue;
        const std::string parent = stripSlash(t.header.frame_id),
                          child = stripSlash(t.child_frame_id);
        if (parent == odom_frame && child == base_frame) {
          odom.push_back({t.header.stamp.toSec(), p});
          while (odom.size() > 200) odom.pop_front();
        } else if (parent == base_frame && topic == o.tf_static_topic) {
          // base_link -> laser (the frame of the robot scans, checked per scan)
          laser_on_base = p;
          laser_frame = child;
          have_laser = true;
        }
      }
      while (!pending.empty() && processRobotScan(*pending.front(), false)) pending.pop_front();
    } else if (topic == o.scan_topic) {
      if (auto s = msg.instantiate<sensor_msgs::LaserScan>()) {
        pending.push_back(s);
        while (!pending.empty() && processRobotScan(*pending.front(), false)) pending.pop_front();
      }
    } else {
      const auto it = sensor_by_topic.find(topic);
      if (it == sensor_by_topic.end()) continue;
      if (auto s = msg.instantiate<sensor_msgs::LaserScan>()) {
        const ScanError e = sharing.addSensorScan(it->second, ros_conv::fromROS(*s));
        if (e != ScanError::kOk && sharing.status(it->second).rejected_scans <= 3)
          std::cerr << "mapshare_replay: dropping a scan of sensor " << sensors[it->second].id
                    << ": " << toString(e) << "\n";
      }
    }
    const double frac =
        bag_end > bag_begin ? (msg.getTime().toSec() - bag_begin) / (bag_end - bag_begin) : 1.0;
    const double el =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_loop).count();
    progress.update(frac, el > 0 ? processed / el : 0.0, frac > 0 ? el * (1 - frac) / frac : 0.0);
  }
  for (auto& s : pending) processRobotScan(*s, true);
  pending.clear();
  progress.update(1.0, 0, 0, true);

  // Re-evaluate the sensors against the final best particle's trajectory.
  const auto traj = slam->trajectory();
  std::map<double, Pose2> by_stamp(traj.begin(), traj.end());
  sharing.finalize([&](double t, Pose2& p) {
    const auto it = by_stamp.find(t);
    if (it == by_stamp.end()) return false;
    p = it->second;
    return true;
  });

  ReplayReport rep;
  rep.mode = toString(o.mode);
  rep.seed = o.seed;
  rep.bag = o.bag;
  rep.calibration = sharing.calibration();
  for (size_t i = 0; i < sharing.size(); ++i) rep.sensors.push_back(sharing.status(i));
  rep.truth = truth;
  rep.has_truth_trajectory = !truth_traj.empty();
  rep.slam = trajectoryError(traj, truth_traj);
  rep.particles = static_cast<int>(slam->particlePoses().size());
  rep.keyframes = slam->keyframes();
  timing.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  timing.bag_s = bag_end - bag_begin;
  rep.timing = timing;
  for (size_t i = 0; i < sharing.size(); ++i)
    if (sharing.status(i).scans == 0)
      std::cerr << "mapshare_replay: sensor " << sensors[i].id << " (" << sensors[i].scan_topic
                << ") published no scan in the bag\n";
    else if (sharing.status(i).comparisons.empty())
      std::cerr << "mapshare_replay: sensor " << sensors[i].id
                << " was never visited by the robot: state unseen\n";

  try {
    const GridMap map = slam->map();
    saveCalibrationYaml(o.out_dir + "/calibration.yaml", rep.calibration);
    writeFileAtomic(o.out_dir + "/trajectory.tum", toTum(traj));
    if (!map.empty()) saveMapServerMap(map, o.out_dir + "/map");
    writeFileAtomic(o.out_dir + "/report.json", reportJson(rep));
    std::vector<std::string> figs;
    if (o.figures) {
      drawMapFigure(o.out_dir + "/map_sensors.png", map, rep, traj, truth_traj);
      figs.push_back("map_sensors.png");
      drawComparisonsFigure(o.out_dir + "/comparisons.png", rep);
      figs.push_back("comparisons.png");
      for (size_t i = 0; i < sharing.size(); ++i) {
        const auto lm = sharing.localMap(i);
        if (!lm || !sharing.status(i).finalized) continue;
        // Every robot scan compared with this sensor, placed by the final trajectory, in the
        // sensor frame of the final estimate.
        std::vector<Point2> pts, tmp;
        const Pose2 inv = sharing.status(i).final_pose.inverse();
        for (const auto& [stamp, scan] : sharing.storedScans(i)) {
          const auto it = by_stamp.find(stamp);
          if (it == by_stamp.end()) continue;
          transformPoints(inv.compose(it->second), *scan, tmp);
          pts.insert(pts.end(), tmp.begin(), tmp.end());
        }
        const std::string f = "sensor_" + std::to_string(sensors[i].id) + ".png";
        drawSensorFigure(o.out_dir + "/" + f, *lm, pts);
        figs.push_back(f);
      }
    }
    writeFileAtomic(o.out_dir + "/report.md", reportMarkdown(rep, figs));
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: cannot write results to '" << o.out_dir << "': " << e.what()
              << "\n";
    return EXIT_FAILURE;
  }
  if (!o.quiet) {
    std::printf(
        "replayed %zu robot scans (%d RBPF steps) in %.2f s: %.1fx real time, scan p50 %.1f ms p99 "
        "%.1f ms\n",
        processed, rep.keyframes, timing.wall_s,
        timing.wall_s > 0 ? timing.bag_s / timing.wall_s : 0.0, percentile(timing.scan_ms, 50),
        percentile(timing.scan_ms, 99));
    if (bad_scans + no_tf + unknown_frame)
      std::printf(
          "dropped robot scans: %zu invalid, %zu without odometry, %zu without laser transform\n",
          bad_scans, no_tf, unknown_frame);
  }
  return EXIT_SUCCESS;
}

int runReplayTool(int argc, char** argv) {
  ReplayOptions o;
  if (!parseReplayArgs(argc, argv, o)) return EXIT_FAILURE;
  return runReplay(o);
}

}  // namespace ispace_mapshare
