#include "ispace_mapshare/ros/tools/replay_tool.h"

#include <rosbag/bag.h>
#include <ros/exception.h>
#include <rosbag/view.h>
#include <sensor_msgs/LaserScan.h>
#include <dirent.h>
#include <sys/stat.h>
#include <tf2/buffer_core.h>
#include <tf2_msgs/TFMessage.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <deque>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <tuple>

#include "ispace_mapshare/core/parallel.h"
#include "ispace_mapshare/eval/evaluation.h"
#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/io/map_io.h"
#include "ispace_mapshare/io/yaml_util.h"
#include "ispace_mapshare/refine/sharing_refinement.h"
#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/refine/live_global_search.h"
#include "ispace_mapshare/refine/live_robot_fit.h"
#include "ispace_mapshare/slam/slam_engine.h"
#include "ispace_mapshare/ros/conversions.h"
#include "ispace_mapshare/ros/robot_step.h"
#include "ispace_mapshare/ros/tools/args.h"

namespace ispace_mapshare {

namespace {
const char* kUsage =
    "usage: mapshare_replay --bag B --sensors S.yaml --out DIR [options]\n"
    "  --ground-truth G.yaml            actual sensor poses (errors in the report)\n"
    "  --ground-truth-trajectory T.tum  robot ground truth (ATE in the report)\n"
    "  --mode proposed|count_only|none  the paper's three systems (default proposed)\n"
    "  --particles N                    RBPF particles (default: the ini's sampleSize)\n"
    "  --seed K                         random seed (default 1): same seed, same result\n"
    "  --profile real|paper             config/PROFILE.ini + .yaml (default real: each scan's\n"
    "                                   range_max capped at 30 m; paper: the paper's 5 m, 100 mm)\n"
    "  --config slam.ini                MRPT RBPF ini (overrides the profile's)\n"
    "  --scan-topic T                   robot LaserScan topic (default /scan)\n"
    "  --odom-frame F --base-frame F    TF frames (default odom, base_link)\n"
    "  --max-range M                    robot laser range cap (overrides the profile's max_range)\n"
    "  --no-refine                      skip the final joint refinement (keyframes + sensors)\n"
    "  --footprint \"[[x,y],...]\"        the robot's outline the sensors see (move_base format;\n"
    "                                   default a Pioneer 3-DX, 0.455 x 0.381 m)\n"
    "  --no-robot-detection             do not use the sensors' detections of the robot\n"
    "  --no-live-robot-fit              use them at the end only, not to restart the filters of\n"
    "                                   sensors they place far off while the robot maps\n"
    "  --no-filter-sightings            nor as a likelihood in the sensors' particle filters\n"
    "  --no-live-search                 search sensors without a guess in the robot's map at\n"
    "                                   the end only, not every few seconds while it maps\n"
    "  --no-figures                     skip the PNG figures\n"
    "  --quiet                          no progress output\n"
    "A bag without sensors (or --sensors with an empty list) just runs SLAM.\n";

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

Profile loadProfile(const std::string& name) {
  if (name != "real" && name != "paper")
    throw args::ArgError("--profile '" + name + "' must be real or paper");
  Profile p;
  const std::string base = std::string(ISPACE_MAPSHARE_SHARE_DIR) + "/config/" + name;
  p.ini = base + ".ini";
  p.yaml = base + ".yaml";
  const YAML::Node root = yaml_util::load(yaml_util::readConfigFile(p.yaml), p.yaml);
  p.max_range = yaml_util::getDouble(root, "max_range", "max_range", p.yaml, true, 0.0);
  if (!(p.max_range > 0.0)) throw ConfigError(p.yaml, "max_range", "must be > 0");
  p.particles = yaml_util::getInt(root, "particles", "particles", p.yaml, false, 0);
  if (p.particles < 0 || p.particles > 10000)
    throw ConfigError(p.yaml, "particles", "must be from 0 (the ini's) to 10000");
  return p;
}

bool parseReplayArgs(int argc, char** argv, ReplayOptions& o) {
  std::string profile = "real";
  bool ini_given = false, range_given = false, particles_given = false;
  const auto option = [&](const std::string& a, args::ArgReader& r) {
    std::string* text = a == "--bag"                       ? &o.bag
                        : a == "--sensors"                 ? &o.sensors_yaml
                        : a == "--ground-truth"            ? &o.ground_truth
                        : a == "--ground-truth-trajectory" ? &o.ground_truth_tum
                        : a == "--config"                  ? &o.ini
                        : a == "--out"                     ? &o.out_dir
                        : a == "--scan-topic"              ? &o.scan_topic
                        : a == "--odom-frame"              ? &o.odom_frame
                        : a == "--base-frame"              ? &o.base_frame
                                                           : nullptr;
    if (text) {
      *text = r.value();
      ini_given = ini_given || text == &o.ini;
    } else if (a == "--profile") {
      profile = r.value();
    } else if (a == "--mode") {
      const std::string v = r.value();
      if (!parseMapSharingMode(v, o.mode))
        throw args::ArgError("--mode '" + v + "' must be proposed, count_only or none");
    } else if (a == "--particles") {
      o.particles = static_cast<int>(r.integer(1, 10000));
      particles_given = true;
    } else if (a == "--seed") {
      o.seed = static_cast<uint64_t>(r.integer(0, std::numeric_limits<int32_t>::max()));
    } else if (a == "--max-range") {
      o.robot_max_range = r.real(0.05, 1000.0);
      range_given = true;
    } else if (a == "--no-refine") {
      o.refine = false;
    } else if (a == "--no-robot-detection") {
      o.robot_detection = false;
    } else if (a == "--no-live-robot-fit") {
      o.live_robot_fit = false;
    } else if (a == "--no-filter-sightings") {
      o.filter_sightings = false;
    } else if (a == "--no-live-search") {
      o.live_search = false;
    } else if (a == "--footprint") {
      const std::string v = r.value();
      try {
        o.footprint = parseFootprintString(v);
      } catch (const std::invalid_argument& e) {
        throw args::ArgError(std::string("--footprint: ") + e.what());
      }
    } else if (a == "--no-figures") {
      o.figures = false;
    } else if (a == "--quiet") {
      o.quiet = true;
    } else {
      args::unknownOption(a);
    }
  };
  const auto check = [&] {
    if (o.bag.empty() || o.out_dir.empty()) throw args::ArgError("--bag and --out are required");
    // The profile fills what the command line did not give, whatever the order of the options.
    Profile pr;
    try {
      pr = loadProfile(profile);
    } catch (const ConfigError& e) {  // an installed profile that does not load
      throw args::ArgError(std::string("--profile ") + profile + ": " + e.what());
    }
    o.profile = profile;
    if (!ini_given) o.ini = pr.ini;
    if (!range_given) o.robot_max_range = pr.max_range;
    if (!particles_given) o.particles = pr.particles;
  };
  const args::Parsed p = args::parseCommandLine(argc, argv, "mapshare_replay", kUsage, option, check);
  if (p == args::Parsed::kHelp) std::exit(EXIT_SUCCESS);
  if (p == args::Parsed::kError) return false;
  o.scan_topic = "/" + stripLeadingSlash(o.scan_topic);
  o.odom_frame = stripLeadingSlash(o.odom_frame);
  o.base_frame = stripLeadingSlash(o.base_frame);
  return true;
}

namespace {

volatile std::sig_atomic_t g_interrupted = 0;
extern "C" void onInterrupt(int) { g_interrupted = 1; }

/** \brief Robot scans wait here until the bag's /tf covers their stamp, as a tf2 MessageFilter
 * holds them in the nodes. A scan is dropped alone (never stalling the queue) when it can no
 * longer become usable: invalid, older than the last one used, or still without a transform
 * when the odometry is already past its stamp. */
class Replay {
 public:
  Replay(const ReplayOptions& o, SlamEngine& slam, MapSharing& sharing,
         const std::vector<SensorConfig>& sensors)
      : o_(o), slam_(slam), sharing_(sharing), sensors_(sensors), tf_(ros::Duration(60.0)) {
    for (size_t i = 0; i < sensors.size(); ++i)
      sensor_by_topic_["/" + stripLeadingSlash(sensors[i].scan_topic)] = i;
  }

  /** \brief Every /tf_static of the bag first: a static transform recorded after the first
   * scans (rosbag record started before the publisher) is valid from the start. */
  void loadStatic(rosbag::Bag& bag) {
    rosbag::View statics(bag, rosbag::TopicQuery(o_.tf_static_topic));
    for (const rosbag::MessageInstance& m : statics)
      if (const auto tf = m.instantiate<tf2_msgs::TFMessage>()) addTf(*tf, true);
  }

  void onMessage(const rosbag::MessageInstance& msg) {
    const std::string& topic = msg.getTopic();
    if (topic == o_.tf_topic) {
      if (const auto tf = msg.instantiate<tf2_msgs::TFMessage>()) addTf(*tf, false);
      drain(false);
    } else if (topic == o_.scan_topic) {
      if (auto s = msg.instantiate<sensor_msgs::LaserScan>()) {
        pending_.push_back(s);
        drain(false);
      }
    } else if (topic != o_.tf_static_topic) {
      const auto it = sensor_by_topic_.find(topic);
      if (it == sensor_by_topic_.end()) return;
      if (auto s = msg.instantiate<sensor_msgs::LaserScan>())
        sensor_pending_.push_back({it->second, std::move(s)});
      // (A bag without robot scans, or a long wait for odometry, holds no more than this.)
      if (sensor_pending_.size() >= kMaxPendingSensorScans) applySensorScans();
    }
  }

  /** \brief At the end of the bag: what still waits has no odometry after it. */
  void flush() {
    applySensorScans();
    drain(true);
  }

  size_t processed() const { return processed_; }
  /** \brief Robot scans used that had at least one valid return. */
  size_t withReturns() const { return with_returns_; }
  const ReplayTiming& timing() const { return timing_; }
  ReplayTiming& timing() { return timing_; }
  const LiveRobotFitter& liveFits() const { return live_; }
  const LiveGlobalSearcher& liveSearches() const { return search_; }
  const KeyframeRecorder& keyframes() const { return recorder_; }
  /** \brief The robot scan of every keyframe, in order (to draw the refined map). */
  const std::vector<RobotScan>& keyframeScans() const { return keyframe_scans_; }
  /** Every robot scan used, in order, as the localisation of the poses uses them. */
  const std::vector<TimedScan>& scans() const { return scans_; }
  /** \brief Dropped robot scans by reason, for the summary. */
  const std::map<std::string, size_t>& drops() const { return drops_; }

 private:
  void addTf(const tf2_msgs::TFMessage& m, bool is_static) {
    for (auto t : m.transforms) {
      t.header.frame_id = stripLeadingSlash(t.header.frame_id);
      t.child_frame_id = stripLeadingSlash(t.child_frame_id);
      try {
        tf_.setTransform(t, "bag", is_static);
      } catch (const std::exception& e) {
        if (bad_tf_++ < 5) std::cerr << "mapshare_replay: transform ignored: " << e.what() << "\n";
        continue;
      }
      if (!is_static && t.child_frame_id == o_.base_frame)
        latest_odom_ = std::max(latest_odom_, t.header.stamp.toSec());
    }
  }

  void drop(const std::string& reason, double stamp) {
    if (drops_[reason]++ < 3)
      std::cerr << "mapshare_replay: robot scan at " << std::fixed << stamp << " dropped: "
                << reason << "\n";
  }

  /** \brief The fixed sensors' scans received since the last robot scan, before the next one
   * uses them (the robot's step reads their local maps and detections; so does the end of the
   * run), or when kMaxPendingSensorScans wait: each sensor's in order,
   * the sensors on the threads (each has its own map builder and detections; nothing else is
   * written), the drops reported in the bag's order. The same state as one scan at a time. */
  void applySensorScans() {
    if (sensor_pending_.empty()) return;
    std::vector<std::vector<size_t>> of(sensors_.size());
    for (size_t k = 0; k < sensor_pending_.size(); ++k) of[sensor_pending_[k].first].push_back(k);
    std::vector<size_t> busy;
    for (size_t i = 0; i < of.size(); ++i)
      if (!of[i].empty()) busy.push_back(i);
    std::vector<std::string> why(sensor_pending_.size());
    parallelFor(busy.size(), hardwareThreads(), [&](size_t b, int) {
      const size_t i = busy[b];
      for (const size_t k : of[i])
        why[k] = sensorStep(sharing_, i, sensors_[i], *sensor_pending_[k].second);
    });
    for (size_t k = 0; k < why.size(); ++k)
      if (!why[k].empty() && sensor_drops_++ < 5)
        std::cerr << "mapshare_replay: dropping a scan of sensor "
                  << sensors_[sensor_pending_[k].first].id << ": " << why[k] << "\n";
    sensor_pending_.clear();
  }

  void drain(bool final_flush) {
    while (!pending_.empty()) {
      const sensor_msgs::LaserScan& m = *pending_.front();
      const double stamp = m.header.stamp.toSec();
      RobotScan rs;
      std::string why;
      const PrepareStatus st =
          prepareRobotScan(m, tf_, o_.odom_frame, o_.base_frame, o_.robot_max_range, rs, why);
      if (st == PrepareStatus::kNoTransform && !final_flush && stamp >= latest_odom_) return;
      pending_.pop_front();
      if (st == PrepareStatus::kInvalidScan) {
        drop(why, stamp);
      } else if (st == PrepareStatus::kNoTransform) {
        drop("no transform at its stamp (" + why + ")", stamp);
      } else if (stamp <= last_stamp_) {
        drop("out of order (not after the previous scan)", stamp);
      } else {
        if (last_stamp_ > -1e300 && stamp - last_stamp_ > kGapWarning)
          std::cerr << "mapshare_replay: warning: no robot scan for " << stamp - last_stamp_
                    << " s before " << std::fixed << stamp << " (a gap in the recording?)\n";
        if (last_stamp_ == -1e300) first_stamp_ = stamp;
        last_stamp_ = stamp;
        with_returns_ += !rs.points_in_base.empty();
        applySensorScans();
        const auto t0 = std::chrono::steady_clock::now();
        const RobotStepResult step = robotStep(rs, &slam_, sharing_.termSensors(), &sharing_);
        if (o_.live_robot_fit)
          for (const LiveRobotFitEvent& e : live_.update(sharing_, stamp))
            if (e.seeded && !o_.quiet)
              std::fprintf(stderr,
                           "mapshare_replay: sensor %d restarted from %zu detections of the robot "
                           "at %.1f s (%.2f m from its estimate)\n",
                           sensors_[e.sensor].id, e.detections, stamp - first_stamp_,
                           std::hypot(e.pose.x - e.before.x, e.pose.y - e.before.y));
        if (o_.live_search)
          for (const LiveSearchEvent& e :
               search_.update(sharing_, stamp, [this] { return slam_.map(); }))
            if (e.seeded && !o_.quiet)
              std::fprintf(stderr,
                           "mapshare_replay: sensor %d restarted from the global search at %.1f s "
                           "(%.2f m from its estimate; score %.2f, its pose scored %.2f)\n",
                           sensors_[e.sensor].id, stamp - first_stamp_,
                           std::hypot(e.modes[0].x - e.before.x, e.modes[0].y - e.before.y),
                           e.best_score, e.current_score);
        // Every pose is localised at the end (refine/scan_localisation.h).
        if (slam_.refineParams().localise_scans)
          scans_.push_back(TimedScan::of(stamp, rs.points_in_base, slam_.refineParams()));
        if (step.slam_ran) {  // an RBPF step: a keyframe of the final refinement
          recorder_.add(stamp, rs.base_in_fixed, rs.points_in_base);
          keyframe_scans_.push_back(std::move(rs));
        }
        timing_.scan_ms.push_back(std::chrono::duration<double, std::milli>(
                                      std::chrono::steady_clock::now() - t0)
                                      .count());
        ++processed_;
      }
    }
  }

  const ReplayOptions& o_;
  SlamEngine& slam_;
  MapSharing& sharing_;
  const std::vector<SensorConfig>& sensors_;
  tf2::BufferCore tf_;
  std::map<std::string, size_t> sensor_by_topic_;
  std::deque<sensor_msgs::LaserScan::ConstPtr> pending_;
  /** The fixed sensors' scans not applied yet (applySensorScans), with their sensor's index. */
  std::vector<std::pair<size_t, sensor_msgs::LaserScan::ConstPtr>> sensor_pending_;
  double latest_odom_ = -1e300, last_stamp_ = -1e300, first_stamp_ = 0.0;
  size_t processed_ = 0, with_returns_ = 0, sensor_drops_ = 0, bad_tf_ = 0;
  static constexpr double kGapWarning = 5.0;  ///< s between robot scans that is worth a word
  static constexpr size_t kMaxPendingSensorScans = 256;
  std::map<std::string, size_t> drops_;
  ReplayTiming timing_;
  KeyframeRecorder recorder_;
  std::vector<RobotScan> keyframe_scans_;
  std::vector<TimedScan> scans_;
  LiveRobotFitter live_;
  LiveGlobalSearcher search_;
};

/** Removes what an interrupted earlier run left in \a dir: its manifest (the folder is complete
 * only once this run writes a new one) and stale temporary files of atomic writes. */
void clearIncomplete(const std::string& dir) {
  std::remove((dir + "/manifest.json").c_str());
  if (DIR* d = ::opendir(dir.c_str())) {
    while (const dirent* e = ::readdir(d)) {
      const std::string n = e->d_name;
      if (n.find(".tmp.") != std::string::npos) std::remove((dir + "/" + n).c_str());
    }
    ::closedir(d);
  }
}

/** manifest.json, written last: every output of this run with its size. A folder without it (or
 * with files it does not list) holds an incomplete or mixed run. */
void writeManifest(const std::string& dir, const ReplayReport& rep, const std::vector<std::string>& files) {
  std::string j = "{\"complete\": true, \"mode\": \"" + rep.mode + "\", \"seed\": " +
                  std::to_string(rep.seed) + ", \"interrupted\": " + (rep.interrupted ? "true" : "false") +
                  ", \"files\": [";
  for (size_t k = 0; k < files.size(); ++k) {
    struct stat st {};
    const long long bytes = ::stat((dir + "/" + files[k]).c_str(), &st) == 0 ? st.st_size : -1;
    j += std::string(k ? ", " : "") + "{\"name\": \"" + files[k] + "\", \"bytes\": " + std::to_string(bytes) + "}";
  }
  writeFileAtomic(dir + "/manifest.json", j + "]}\n");
}

/** \brief Writes calibration, trajectory, map, report.json, figures and report.md, then the
 * manifest. */
void writeOutputs(const ReplayOptions& o, const GridMap& map, const MapSharing& sharing,
                  const ReplayReport& rep, const std::vector<TimedPose>& traj,
                  const std::vector<TimedPose>& truth_traj) {
  clearIncomplete(o.out_dir);
  std::map<double, Pose2> by_stamp(traj.begin(), traj.end());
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
      const std::string f = "sensor_" + std::to_string(sharing.status(i).config.id) + ".png";
      drawSensorFigure(o.out_dir + "/" + f, *lm, pts);
      figs.push_back(f);
    }
  }
  writeFileAtomic(o.out_dir + "/report.md", reportMarkdown(rep, figs));
  std::vector<std::string> files{"calibration.yaml", "trajectory.tum", "report.json", "report.md"};
  if (!map.empty()) files.insert(files.end(), {"map.pgm", "map.yaml"});
  files.insert(files.end(), figs.begin(), figs.end());
  writeManifest(o.out_dir, rep, files);
}

RefinementSummary summarise(const SharingRefinement& ref, const std::vector<TimedPose>& traj,
                            const std::vector<TimedPose>& truth_traj) {
  RefinementSummary f;
  f.ran = ref.ran;
  f.skipped = ref.skipped;
  if (!ref.ran) return f;
  const JointRefineResult& r = ref.result;
  f.seconds = r.seconds;
  f.without_seconds = ref.times.report_only;
  f.path_s = ref.times.path;
  f.robot_fits_s = ref.times.robot_fits;
  f.sensors_s = ref.times.sensors;
  f.localise_s = ref.times.localise;
  f.joint_ran = ref.joint_ran;
  f.joint_rejected = ref.joint_rejected;
  f.spread_joint = ref.spread_joint;
  f.keyframes = r.keyframes.size();
  f.scan_pairs = r.scan_pairs;
  f.loop_pairs = r.loop_pairs;
  f.rejected_pairs = r.rejected_pairs;
  f.held_closures = r.held_closures;
  f.loop_searched = r.loop_search.searched;  // eval does not depend on refine: copied
  f.loop_matches = r.loop_search.matches;
  f.loop_closures = r.loop_search.closures;
  f.loop_missed = r.loop_search.missed;
  f.loop_seconds = r.loop_search.seconds;
  f.loop_searches = r.loop_search.searches;
  f.spread_before = ref.spread_before;
  const OdometryCalibration& oc = r.odometry;
  f.odom_estimated = oc.estimated;
  f.odom_scale_error = oc.scale_error, f.odom_scale_error_std = oc.scale_error_std;
  f.odom_drift = oc.drift, f.odom_drift_std = oc.drift_std;
  f.odom_rotation_scale_error = oc.rotation_scale_error;
  f.odom_rotation_scale_error_std = oc.rotation_scale_error_std;
  f.spread_after = ref.spread_after;
  f.path_rejected = ref.path_rejected;
  f.spread_loops = ref.spread_loops;
  f.path_from_loops = ref.path_from_loops;
  f.scans_between = ref.localised.between;
  f.scans_localised = ref.localised.localised;
  f.localise_seconds = ref.localised.seconds;
  f.slam_before = trajectoryError(traj, truth_traj);
  f.has_without = ref.has_without;
  if (ref.has_without) f.slam_without = trajectoryError(ref.trajectory_without, truth_traj);
  for (const RefinedSensor& s : r.sensors) {
    RefinementSummary::Sensor o;
    o.id = s.id;
    o.before = s.before;
    o.after = s.pose;
    o.refined = s.refined;
    o.observable = s.observable;
    o.residuals = s.residuals;
    o.conflicts = s.conflicts;
    o.consistent = s.consistent;
    o.keyframes = s.keyframes;
    o.rms = s.rms;
    o.weak_std_xy = s.weak_std_xy;
    o.weak_direction = s.weak_direction;
    o.yaw_std = s.yaw_std;
    o.robot_detections_used = s.detections;
    o.clock_offset = s.clock_offset;
    f.sensors.push_back(o);
  }
  for (size_t k = 0; k < ref.robot_fits.size() && k < f.sensors.size(); ++k) {
    const RobotTargetFit& fit = ref.robot_fits[k];
    RefinementSummary::Sensor& o = f.sensors[k];
    o.robot_candidates = fit.candidates;
    o.robot_detections = fit.detections;
    o.robot_fit = fit.ok;
    o.robot_from_search = fit.from_search;
    o.robot_message = fit.message;
    o.clock_offset_std = fit.clock_offset_std;
    o.clock_observable = fit.clock_observable;
    o.robot_rms = fit.rms;
    o.robot_coverage = fit.coverage;
    if (!fit.ok) o.clock_offset = 0.0;
  }
  return f;
}

void addRelocations(RefinementSummary& f, const std::vector<Relocation>& reloc) {
  for (const Relocation& r : reloc) {
    RefinementSummary::Relocated x;
    x.id = r.id;
    x.why = r.why;
    x.state = toString(r.state);
    x.best_score = r.search.best.score;
    x.second_score = r.search.second.score;
    x.conflict_ratio = r.conflict_ratio;
    x.robot_in_view = r.robot_in_view;
    x.robot_coverage = r.robot_coverage;
    x.seconds = r.seconds;
    x.search_seconds = r.search_seconds;
    x.map_width_m = r.map_width_m;
    x.map_height_m = r.map_height_m;
    x.map_resolution = r.map_resolution;
    x.evaluated = r.search.evaluated;
    x.before = r.before;
    x.after = r.after;
    for (const Relocation::Mode& m : r.modes)
      x.modes.push_back({m.pose, m.score, m.fits(), m.residuals, m.conflicts});
    f.relocated.push_back(x);
    f.seconds += r.seconds;
    for (auto& s : f.sensors)
      if (s.id == r.id && r.state != SensorState::kInconsistent) {
        s.after = r.after;
        s.consistent = true;
      }
  }
}

/** The global map drawn again from the keyframe scans at their refined poses. */
GridMap renderRefinedMap(const SlamEngine& slam, const std::vector<RobotScan>& scans,
                         const SharingRefinement& ref) {
  std::vector<SlamEngine::RenderScan> rs;
  for (const RobotScan& s : scans) {
    const auto it = std::lower_bound(ref.kf_stamps.begin(), ref.kf_stamps.end(), s.scan.stamp);
    if (it == ref.kf_stamps.end() || *it != s.scan.stamp) continue;
    rs.push_back({ref.result.keyframes[static_cast<size_t>(it - ref.kf_stamps.begin())],
                  s.laser_on_base, &s.scan});
  }
  return slam.renderMap(rs);
}

/** The joint refinement (keyframes + sensors), the map of the refined trajectory, then the global
 * search for the sensors found inconsistent or configured without a guess. \a traj and \a map
 * come in as the RBPF's and go out refined. */
RefinementSummary refineAtTheEnd(const ReplayOptions& o, const SlamEngine& slam, MapSharing& sharing,
                                 const Replay& replay, const std::vector<TimedPose>& truth_traj,
                                 std::vector<TimedPose>& traj, GridMap& map) {
  const auto t0 = std::chrono::steady_clock::now();
  RefinementSummary refinement;
  if (!o.refine || o.mode == MapSharingMode::kNone) {
    refinement.skipped = o.refine ? "mode none (the plain FastSLAM baseline)" : "--no-refine";
    return refinement;
  }
  const SharingRefinement ref = refineSharing(sharing, replay.keyframes().keyframes(), traj,
                                              slam.refineParams(), !truth_traj.empty(),
                                              &replay.scans());
  refinement = summarise(ref, traj, truth_traj);
  const auto since = [&t0] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  if (!ref.ran) {
    std::cerr << "mapshare_replay: joint refinement not run: " << ref.skipped << "\n";
    refinement.phase_seconds = since() - refinement.without_seconds;
    return refinement;
  }
  traj = ref.trajectory;
  const double before_map = since();
  map = renderRefinedMap(slam, replay.keyframeScans(), ref);
  const double before_searches = since();
  refinement.map_s = before_searches - before_map;
  addRelocations(refinement, relocateSensors(sharing, ref, replay.keyframes().keyframes(), map,
                                             slam.refineParams()));
  refinement.searches_s = since() - before_searches;
  refinement.phase_seconds = since() - refinement.without_seconds;
  return refinement;
}

ReplayReport makeReport(const ReplayOptions& o, const SlamEngine& slam, const MapSharing& sharing,
                        const std::vector<TimedPose>& traj, const std::map<int, Pose2>& truth,
                        const std::vector<TimedPose>& truth_traj) {
  ReplayReport rep;
  rep.mode = toString(o.mode);
  rep.profile = o.profile;
  rep.seed = o.seed;
  rep.bag = o.bag;
  rep.calibration = sharing.calibration();
  for (size_t i = 0; i < sharing.size(); ++i) rep.sensors.push_back(sharing.status(i));
  rep.truth = truth;
  rep.has_truth_trajectory = !truth_traj.empty();
  rep.slam = trajectoryError(traj, truth_traj);
  for (size_t i = 0; i < rep.calibration.sensors.size(); ++i) {
    const CalibrationEntry& e = rep.calibration.sensors[i];
    const auto t = truth.find(e.id);
    PoseError local;  // in the map around the sensor: its monitoring area (5 m when unset)
    const double range = i < rep.sensors.size() ? rep.sensors[i].config.monitoring_range : 0.0;
    const double radius = range > 0 ? range : 5.0;
    if (t == truth.end()) continue;
    if (localSensorError(e.pose, t->second, traj, truth_traj, radius, local))
      rep.local_error[e.id] = local;
    if (localSensorError(e.pose, t->second, traj, truth_traj,
                         std::numeric_limits<double>::infinity(), local))
      rep.aligned_error[e.id] = local;
  }
  rep.particles = static_cast<int>(slam.particlePoses().size());
  rep.keyframes = slam.keyframes();
  std::tie(rep.proposals_fitted, rep.proposals_needed) = slam.proposalFits();
  std::tie(rep.slips_checked, rep.slips_corrected) = slam.trackedScans();
  return rep;
}

void warnUnusedSensors(const MapSharing& sharing) {
  for (size_t i = 0; i < sharing.size(); ++i) {
    const SensorStatus& st = sharing.status(i);
    if (st.scans == 0)
      std::cerr << "mapshare_replay: sensor " << st.config.id << " (" << st.config.scan_topic
                << ") published no usable scan in the bag\n";
    else if (st.comparisons.empty())
      std::cerr << "mapshare_replay: sensor " << st.config.id
                << " was never visited by the robot: state unseen\n";
  }
}

std::string laserScanTopics(rosbag::View& view) {
  std::set<std::string> topics;
  for (const rosbag::ConnectionInfo* c : view.getConnections())
    if (c->datatype == "sensor_msgs/LaserScan") topics.insert(c->topic);
  std::string out;
  for (const auto& t : topics) out += (out.empty() ? "" : ", ") + t;
  return out.empty() ? "none" : out;
}

void printSummary(const Replay& r, const ReplayReport& rep) {
  const ReplayTiming& t = rep.timing;
  std::printf(
      "replayed %zu robot scans (%d RBPF steps) in %.2f s: %.1fx real time, scan p50 %.1f ms p99 "
      "%.1f ms\n",
      r.processed(), rep.keyframes, t.wall_s, t.wall_s > 0 ? t.bag_s / t.wall_s : 0.0,
      percentile(t.scan_ms, 50), percentile(t.scan_ms, 99));
  for (const auto& [reason, n] : r.drops())
    std::printf("dropped robot scans: %zu, %s\n", n, reason.c_str());
}

}  // namespace

int runReplay(const ReplayOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  std::vector<SensorConfig> sensors;
  std::map<int, Pose2> truth;
  std::map<int, double> truth_clock;
  std::vector<TimedPose> truth_traj;
  std::unique_ptr<SlamEngine> slam;
  rosbag::Bag bag;
  try {
    if (!o.sensors_yaml.empty()) sensors = loadSensorsYaml(o.sensors_yaml);
    if (!o.ground_truth.empty()) truth = loadGroundTruthSensors(o.ground_truth, &truth_clock);
    if (!o.ground_truth_tum.empty()) truth_traj = loadTum(o.ground_truth_tum);
    SlamEngineParams sp;
    sp.ini_file = o.ini;
    sp.particles = o.particles;
    sp.seed = o.seed;
    sp.robot_max_range = o.robot_max_range;
    sp.distributed_sensor_term = o.mode != MapSharingMode::kNone;
    slam = std::make_unique<SlamEngine>(sp);
    if (o.mode != MapSharingMode::kNone && !sensors.empty() && !slam->hasDistributedSensorsMap())
      throw std::invalid_argument("--mode " + std::string(toString(o.mode)) +
                                  " adds the distributed-sensor term, but the ini '" + o.ini +
                                  "' has no 'distributedSensorsMap_count = 1' in "
                                  "[MappingApplication] (or use --mode none: plain FastSLAM)");
    bag.open(o.bag, rosbag::bagmode::Read);
    args::ensureWritableDir(o.out_dir);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: " << e.what() << "\n";
    return EXIT_FAILURE;
  }
  MapSharingParams mp;
  mp.mode = o.mode;
  mp.filter.seed = o.seed;
  mp.detection.enabled = o.robot_detection;
  mp.detection.footprint = o.footprint;
  mp.filter.sighting.enabled = o.filter_sightings;
  MapSharing sharing(sensors, mp);
  Replay replay(o, *slam, sharing, sensors);
  Progress progress;
  progress.quiet = o.quiet;
  const auto t_loop = std::chrono::steady_clock::now();
  // SIGINT / SIGTERM stop the reading; what was processed is finalised and written, flagged.
  std::signal(SIGINT, onInterrupt);
  std::signal(SIGTERM, onInterrupt);
  // A bag damaged after its index (a copy cut short, a bad chunk) throws while it is read: the
  // reading stops there and what was read is finalised and written, as after SIGINT, and the run
  // fails naming the bag.
  std::string read_error;
  std::unique_ptr<rosbag::View> view;
  double bag_begin = 0.0, bag_end = 0.0;
  try {
    replay.loadStatic(bag);
    view = std::make_unique<rosbag::View>(bag);
    bag_begin = view->getBeginTime().toSec();
    bag_end = view->getEndTime().toSec();
    for (const rosbag::MessageInstance& msg : *view) {
      if (g_interrupted) break;
      replay.onMessage(msg);
      const double frac =
          bag_end > bag_begin ? (msg.getTime().toSec() - bag_begin) / (bag_end - bag_begin) : 1.0;
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t_loop).count();
      progress.update(frac, el > 0 ? replay.processed() / el : 0.0,
                      frac > 0 ? el * (1 - frac) / frac : 0.0);
    }
  } catch (const ros::Exception& e) {  // rosbag::BagException is one; so is a bad message
    read_error = e.what();
  }
  if (!read_error.empty())
    std::cerr << "mapshare_replay: the bag '" << o.bag << "' cannot be read to its end ("
              << read_error << "): the results cover the " << replay.processed()
              << " robot scans read before it\n";
  replay.flush();
  progress.update(1.0, 0, 0, true);

  // Re-evaluate the sensors against the final best particle's trajectory.
  const auto traj = slam->trajectory();
  const std::map<double, Pose2> by_stamp(traj.begin(), traj.end());
  sharing.finalize([&](double t, Pose2& p) {
    const auto it = by_stamp.find(t);
    if (it == by_stamp.end()) return false;
    p = it->second;
    return true;
  });

  const Calibration mapping_calibration = sharing.calibration();
  std::vector<TimedPose> final_traj = traj;
  GridMap map = slam->map();
  const RefinementSummary refinement =
      refineAtTheEnd(o, *slam, sharing, replay, truth_traj, final_traj, map);

  ReplayReport rep = makeReport(o, *slam, sharing, final_traj, truth, truth_traj);
  rep.truth_clock_offset = truth_clock;
  rep.mapping_calibration = mapping_calibration;
  for (size_t i = 0; i < mapping_calibration.sensors.size() && i < rep.sensors.size(); ++i) {
    // The filters' estimate in the SLAM's own map around the sensor (its error there, not the
    // map's): the RBPF's path within the monitoring range fitted onto the truth first.
    const CalibrationEntry& e = mapping_calibration.sensors[i];
    const auto t = truth.find(e.id);
    const double range = rep.sensors[i].config.monitoring_range;
    PoseError local;
    if (t != truth.end() && localSensorError(e.pose, t->second, traj, truth_traj,
                                             range > 0 ? range : 5.0, local))
      rep.mapping_local_error[e.id] = local;
  }
  rep.refinement = refinement;
  rep.interrupted = g_interrupted != 0;
  rep.read_error = read_error;
  if (rep.interrupted)
    std::cerr << "mapshare_replay: interrupted: writing the results of what was read so far\n";
  rep.timing = replay.timing();
  rep.timing.live_fit_s = replay.liveFits().seconds();
  rep.timing.live_fits = replay.liveFits().fits();
  rep.timing.live_seeds = replay.liveFits().seeds();
  rep.timing.live_search_s = replay.liveSearches().seconds();
  rep.timing.live_searches = replay.liveSearches().searches();
  rep.timing.live_search_seeds = replay.liveSearches().seeds();
  rep.timing.wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  rep.timing.bag_s = std::max(0.0, bag_end - bag_begin);
  warnUnusedSensors(sharing);
  try {
    writeOutputs(o, map, sharing, rep, final_traj, truth_traj);
  } catch (const std::exception& e) {
    std::cerr << "mapshare_replay: cannot write results to '" << o.out_dir << "': " << e.what()
              << "\n";
    return EXIT_FAILURE;
  }
  if (!o.quiet) printSummary(replay, rep);
  if (rep.interrupted) return 130;  // the shell's code for SIGINT: outputs written, run not complete
  if (!read_error.empty()) return EXIT_FAILURE;
  if (replay.processed() > 0 && replay.withReturns() == 0) {
    std::cerr << "mapshare_replay: none of the " << replay.processed() << " robot scans on '"
              << o.scan_topic << "' had a valid return within " << o.robot_max_range
              << " m (all +Inf / NaN / out of range): nothing was mapped\n";
    return EXIT_FAILURE;
  }
  if (replay.processed() == 0) {
    std::cerr << "mapshare_replay: no robot scan on '" << o.scan_topic
              << "' could be used: nothing was mapped (the bag's LaserScan topics: "
              << (view ? laserScanTopics(*view) : std::string("unknown"))
              << "; check --scan-topic and the frames " << o.odom_frame
              << " -> " << o.base_frame << " -> laser in /tf and /tf_static)\n";
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}

int runReplayTool(int argc, char** argv) {
  ReplayOptions o;
  if (!parseReplayArgs(argc, argv, o)) return EXIT_FAILURE;
  return runReplay(o);
}

}  // namespace ispace_mapshare
