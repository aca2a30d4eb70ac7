#include "ispace_mapshare/ros/tools/import_tool.h"

#include <rosbag/bag.h>
#include <tf2_msgs/TFMessage.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>
#include <tuple>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/ros/bag_layout.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/tools/args.h"
#include "ispace_mapshare/ros/tools/bag_writer.h"

namespace ispace_mapshare {

namespace {
const char* kUsage =
    "usage: mapshare_import --carmen LOG[.gz] --out DIR [options]\n"
    "  --odometry auto|log|synthetic  a corrected log's odometry: the robot's own, recovered\n"
    "                             from the log's ODOM lines (log: GMapping's corrected logs keep\n"
    "                             it, re-anchored at each scan), or synthesised from the truth\n"
    "                             with the noise below; auto (default) = the log's when it has\n"
    "                             that form\n"
    "  --seed K                   odometry noise seed for corrected logs (default 1)\n"
    "  --odometry-noise PCT,DEG   systematic scale error (%) and heading drift (deg per m) of the\n"
    "                             synthesised odometry (default 1.5,0.8; 0,0 = exact)\n"
    "  --max-range M              readings at or beyond M are 'no return' (+Inf, REP 117;\n"
    "                             default: the log's, else 80 m)\n"
    "  --scan-period S            seconds between scans when the log's stamps do not increase\n"
    "                             (default 0.2)\n"
    "  --corrected yes|no|auto    the log holds a corrected trajectory, not odometry (the SLAM\n"
    "                             benchmarks' *-corrected logs): ground truth + synthesised\n"
    "                             odometry; auto (default) = the file name contains 'corrected'\n"
    "Writes DIR/log.bag (/scan, /tf, /tf_static) and, for a corrected log, DIR/ground_truth.tum\n"
    "(base_link in the frame of the first pose: mapshare_replay's map frame) and DIR/odometry.tum\n"
    "(the odometry alone, a baseline for mapshare_eval).\n";

struct ImportOptions {
  std::string log, out_dir;
  uint64_t seed = 1;
  OdometryNoise noise;
  double max_range = 0.0;
  double scan_period = 0.2;
  std::string corrected = "auto";
  std::string odometry = "auto";
};

bool parseImportArgs(int argc, char** argv, ImportOptions& o) {
  const auto option = [&o](const std::string& a, args::ArgReader& r) {
    if (a == "--carmen") {
      o.log = r.value();
    } else if (a == "--out") {
      o.out_dir = r.value();
    } else if (a == "--seed") {
      o.seed = static_cast<uint64_t>(r.integer(0, std::numeric_limits<int32_t>::max()));
    } else if (a == "--odometry-noise") {
      std::tie(o.noise.trans_pct, o.noise.rot_deg_per_m) =
          args::parsePair(a, r.value(), "PCT,DEG_PER_M", 0.0, 50.0, 0.0, 90.0);
    } else if (a == "--max-range") {
      o.max_range = r.real(0.1, 1000.0);
    } else if (a == "--corrected") {
      o.corrected = r.value();
      if (o.corrected != "yes" && o.corrected != "no" && o.corrected != "auto")
        throw args::ArgError("--corrected '" + o.corrected + "' must be yes, no or auto");
    } else if (a == "--odometry") {
      o.odometry = r.value();
      if (o.odometry != "auto" && o.odometry != "log" && o.odometry != "synthetic")
        throw args::ArgError("--odometry '" + o.odometry + "' must be auto, log or synthetic");
    } else if (a == "--scan-period") {
      o.scan_period = r.real(1e-3, 60.0);
    } else {
      args::unknownOption(a);
    }
  };
  const auto check = [&o] {
    if (o.log.empty() || o.out_dir.empty()) throw args::ArgError("--carmen and --out are required");
  };
  const args::Parsed p = args::parseCommandLine(argc, argv, "mapshare_import", kUsage, option, check);
  if (p == args::Parsed::kHelp) std::exit(EXIT_SUCCESS);
  if (p == args::Parsed::kError) return false;
  return true;
}

/** The scan's stamps, or index * period when they do not increase (some logs carry 0). */
std::vector<double> scanStamps(const CarmenLog& log, double period) {
  std::vector<double> t;
  bool increasing = true;
  for (size_t k = 0; k < log.scans.size(); ++k) {
    t.push_back(log.scans[k].stamp);
    if (k > 0 && !(t[k] > t[k - 1])) increasing = false;
  }
  if (!increasing) {
    std::cerr << "mapshare_import: warning: the log's scan stamps do not increase; using one scan "
                 "every "
              << period << " s\n";
    for (size_t k = 0; k < t.size(); ++k) t[k] = period * static_cast<double>(k);
  }
  // ROS time 0 means "latest" to tf2: move logs stamped from 0 to a plausible epoch.
  const double shift = !t.empty() && t.front() < 1e6 ? 1.7e9 : 0.0;
  for (double& x : t) x += shift;
  return t;
}

LaserScan2D toScan(const CarmenScan& c, double stamp, double max_range) {
  LaserScan2D s;
  s.stamp = stamp;
  s.angle_min = c.angle_min;
  s.angle_increment = c.angle_increment;
  s.angle_max = c.angle_min + c.angle_increment * static_cast<double>(c.ranges.size() - 1);
  s.range_min = 0.01;
  s.range_max = max_range;
  for (float r : c.ranges)
    s.ranges.push_back(!(r > 0.0f)      ? std::numeric_limits<float>::quiet_NaN()
                       : r >= max_range ? std::numeric_limits<float>::infinity()
                                        : r);
  return s;
}
}  // namespace

std::vector<Pose2> synthesiseOdometry(const std::vector<Pose2>& truth, const OdometryNoise& n,
                                      uint64_t seed) {
  std::mt19937_64 rng(seed * 7919 + 3);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::bernoulli_distribution coin(0.5);
  const double scale = (coin(rng) ? 1 : -1) * n.trans_pct / 100.0;
  const double drift = (coin(rng) ? 1 : -1) * deg2rad(n.rot_deg_per_m);
  const bool exact = n.trans_pct == 0.0 && n.rot_deg_per_m == 0.0;
  std::vector<Pose2> odo;
  if (truth.empty()) return odo;
  odo.push_back(truth.front());
  for (size_t k = 1; k < truth.size(); ++k) {
    Pose2 d = truth[k - 1].inverse().compose(truth[k]);
    if (!exact) {
      const double step = std::hypot(d.x, d.y);
      const double sxy = 0.002 + 0.01 * step, syaw = deg2rad(0.05) + 0.01 * std::fabs(d.yaw);
      d = {d.x * (1 + scale) + sxy * n01(rng), d.y * (1 + scale) + sxy * n01(rng),
           wrapAngle(d.yaw + drift * step + syaw * n01(rng))};
    }
    odo.push_back(odo.back().compose(d));
  }
  return odo;
}

int runImportTool(int argc, char** argv) {
  ImportOptions o;
  if (!parseImportArgs(argc, argv, o)) return EXIT_FAILURE;
  CarmenLog log;
  try {
    args::ensureWritableDir(o.out_dir);
    log = readCarmenLog(o.log);
    if (log.scans.empty())
      throw ConfigError(o.log, "FLASER / ROBOTLASER1", "the log has no laser scan");
  } catch (const std::exception& e) {
    std::cerr << "mapshare_import: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  const bool corrected =
      o.corrected == "yes" ||
      (o.corrected == "auto" &&
       o.log.substr(o.log.find_last_of('/') + 1).find("corrected") != std::string::npos);
  if (corrected && !log.odometryEqualsLaserPose())
    std::cerr << "mapshare_import: warning: a corrected log whose odometry differs from its laser "
                 "poses: the laser poses are taken as the truth\n";
  const double max_range = o.max_range > 0 ? o.max_range : 80.0;
  const std::vector<double> stamps = scanStamps(log, o.scan_period);
  // Base poses: corrected logs hold the corrected laser pose; the mount is the front offset.
  const Pose2 mount_flaser{log.frontlaser_offset, 0.0, 0.0};
  std::vector<Pose2> truth, odom;
  for (const CarmenScan& s : log.scans) {
    const Pose2 mount =
        s.has_laser_offset ? s.robot_pose.inverse().compose(s.laser_pose) : mount_flaser;
    truth.push_back(s.laser_pose.compose(mount.inverse()));
    odom.push_back(s.robot_pose);
  }
  std::string odometry_source = "odometry from the log";
  if (corrected) {
    const Pose2 origin_inv = truth.front().inverse();
    for (Pose2& p : truth) p = origin_inv.compose(p);
    std::string why;
    std::vector<bool> measured;
    const std::vector<Pose2> own = o.odometry == "synthetic"
                                       ? std::vector<Pose2>{}
                                       : recoverLogOdometry(log, &measured, &why);
    if (!own.empty()) {
      // The steps the log has no odometry for are synthesised from the truth (same noise model).
      const std::vector<Pose2> syn = synthesiseOdometry(truth, o.noise, o.seed);
      const Pose2 mount_inv = mount_flaser.inverse();  // the log's poses are the laser's
      size_t filled = 0;
      odom.assign(own.size(), Pose2{});
      for (size_t k = 1; k < own.size(); ++k) {
        filled += !measured[k];
        const Pose2 step = measured[k] ? mount_flaser.compose(own[k - 1].inverse().compose(own[k]))
                                             .compose(mount_inv)
                                       : syn[k - 1].inverse().compose(syn[k]);
        odom[k] = odom[k - 1].compose(step);
      }
      odometry_source = "the robot's own odometry";
      if (filled)
        odometry_source += " (" + std::to_string(filled) + " of " +
                           std::to_string(own.size() - 1) +
                           " steps without it in the log synthesised)";
    } else if (o.odometry == "log") {
      std::cerr << "mapshare_import: --odometry log: " << o.log
                << " does not keep the robot's odometry: " << why << "\n";
      return EXIT_FAILURE;
    } else {
      if (o.odometry == "auto")
        std::cerr << "mapshare_import: " << o.log << ": no odometry of the robot to recover ("
                  << why << "); synthesising it\n";
      odom = synthesiseOdometry(truth, o.noise, o.seed);
      odometry_source = "synthesised odometry";
    }
  }
  const std::string bag_path = o.out_dir + "/log.bag", tmp = bag_path + ".part";
  try {
    rosbag::Bag bag(tmp, rosbag::bagmode::Write);
    bag.setCompression(rosbag::compression::LZ4);
    const CarmenScan& first = log.scans.front();
    const Pose2 mount = first.has_laser_offset
                            ? first.robot_pose.inverse().compose(first.laser_pose)
                            : mount_flaser;
    writeTf(bag, bag_layout::kTfStaticTopic, ros::Time(stamps.front()), bag_layout::kBaseFrame,
            bag_layout::kLaserFrame, mount);
    for (size_t k = 0; k < log.scans.size(); ++k) {
      const ros::Time t(stamps[k]);
      // The odometry first: a scan is used once /tf covers its stamp.
      writeTf(bag, bag_layout::kTfTopic, t, bag_layout::kOdomFrame, bag_layout::kBaseFrame,
              odom[k]);
      bag.write(
          bag_layout::kScanTopic, t,
          ros_conv::toROS(toScan(log.scans[k], stamps[k], max_range), bag_layout::kLaserFrame, t));
    }
    bag.close();
    if (std::rename(tmp.c_str(), bag_path.c_str()) != 0)
      throw std::runtime_error("cannot rename " + tmp + ": " + std::strerror(errno));
    if (corrected) {
      std::vector<TimedPose> gt;
      for (size_t k = 0; k < truth.size(); ++k) gt.push_back({stamps[k], truth[k]});
      writeFileAtomic(o.out_dir + "/ground_truth.tum", toTum(gt));
      std::vector<TimedPose> od;  // the odometry alone, as a baseline to score
      for (size_t k = 0; k < odom.size(); ++k) od.push_back({stamps[k], odom[k]});
      writeFileAtomic(o.out_dir + "/odometry.tum", toTum(od));
    }
  } catch (const std::exception& e) {
    std::remove(tmp.c_str());
    std::cerr << "mapshare_import: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  double path = 0.0;
  for (size_t k = 1; k < truth.size(); ++k)
    path += std::hypot(truth[k].x - truth[k - 1].x, truth[k].y - truth[k - 1].y);
  std::printf(
      "%s: %zu scans (%zu beams), %.0f s, path %.1f m, %s -> %s%s\n", o.log.c_str(),
      log.scans.size(), log.scans.front().ranges.size(), stamps.back() - stamps.front(), path,
      corrected ? ("corrected log: ground truth + " + odometry_source).c_str()
                : odometry_source.c_str(),
      bag_path.c_str(), corrected ? " + ground_truth.tum" : "");
  return EXIT_SUCCESS;
}

}  // namespace ispace_mapshare
