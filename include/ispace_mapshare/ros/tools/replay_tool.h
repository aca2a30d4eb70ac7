/** \file
 * \brief mapshare_replay: one process, rosbag C++ API, as fast as the CPU allows, the same core
 * classes as the nodes (SlamEngine + MapSharing); writes calibration, trajectory, map, reports.
 */
#pragma once

#include <cstdint>
#include <string>

#include "ispace_mapshare/core/map_sharing.h"

namespace ispace_mapshare {

/** \brief A configuration profile: config/NAME.ini (the RBPF) + config/NAME.yaml (the nodes'
 * parameters, of which the replay reads max_range and particles). */
struct Profile {
  std::string ini, yaml;
  double max_range = 0.0;  ///< robot laser range cap (m): each scan's range_max, capped here
  int particles = 0;       ///< 0 = the ini's sampleSize
};
/** \brief "real" or "paper"; anything else is an ArgError naming both, a broken file a
 * ConfigError naming it. */
Profile loadProfile(const std::string& name);

struct ReplayOptions {
  std::string bag, sensors_yaml, ground_truth, ground_truth_tum, ini, out_dir;
  std::string profile;  ///< as given to parseReplayArgs (report.json); empty when set directly
  MapSharingMode mode = MapSharingMode::kProposed;
  int particles = 0;  ///< 0 = the ini's
  uint64_t seed = 1;
  std::string scan_topic = "/scan";
  std::string tf_topic = "/tf", tf_static_topic = "/tf_static";
  std::string odom_frame = "odom", base_frame = "base_link", laser_frame = "laser";
  double robot_max_range = 5.0;
  bool refine = true;  ///< the joint refinement at the end (modes proposed and count_only)
  bool robot_detection = true;  ///< the sensors' detections of the robot (--no-robot-detection)
  /** ... also while mapping, to restart filters that are far off (--no-live-robot-fit). */
  bool live_robot_fit = true;
  /** ... and as a likelihood of each particle of the sensors' filters (--no-filter-sightings). */
  bool filter_sightings = true;
  /** The global search of sensors without a guess, while mapping (--no-live-search). */
  bool live_search = true;
  RobotFootprint footprint;     ///< --footprint
  bool figures = true;
  bool quiet = false;
};

/** \brief Parses the command line (exits on --help); returns false and prints why on bad input. */
bool parseReplayArgs(int argc, char** argv, ReplayOptions& o);
/** \brief Runs the replay; returns the process exit code. */
int runReplay(const ReplayOptions& o);
/** \brief main(): parse + run. */
int runReplayTool(int argc, char** argv);

}  // namespace ispace_mapshare
