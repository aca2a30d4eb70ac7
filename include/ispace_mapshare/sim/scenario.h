/** \file
 * \brief Simulated intelligent spaces with ground truth: a world, a robot (Pioneer 3-DX-like
 * differential drive with a Hokuyo on base_link and drifting odometry), fixed LRFs and people
 * walking. Deterministic per seed. The simulation is a stream of time-ordered events handed to
 * a sink (the bag writer, a test, the in-process benchmarks).
 */
#pragma once

#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/robot_detection.h"
#include "ispace_mapshare/sim/world.h"

namespace ispace_mapshare {

struct LaserConfig {
  LaserSpec spec;
  double rate = 10.0;  ///< Hz
};

struct OdometryConfig {
  double trans_pct = 1.0;       ///< systematic scale error of the travelled distance (%)
  double rot_deg_per_m = 0.5;   ///< systematic heading drift per metre travelled (deg/m)
  double noise_xy = 0.002;      ///< per-step Gaussian noise on the distance increment (m)
  double noise_yaw_deg = 0.05;  ///< per-step Gaussian noise on the heading increment (deg)
  double rate = 50.0;           ///< odom -> base_link publication rate (Hz)
};

struct RobotConfig {
  Pose2 start;                    ///< in the map frame (= the world: map is the robot's start)
  std::vector<Point2> waypoints;  ///< driven in order: turn in place, then straight
  double speed = 0.4;             ///< m/s
  double angular_speed = deg2rad(45.0);  ///< rad/s while turning in place
  Pose2 laser_pose{0.15, 0.0, 0.0};      ///< base_link -> laser
  LaserConfig laser;
  OdometryConfig odometry;
  /** The body the fixed sensors see (base_link); YAML robot.footprint, move_base's format. */
  RobotFootprint footprint = RobotFootprint::pioneer3dx();
};

struct FixedSensorConfig {
  SensorConfig config;  ///< id, frame, topic, initial guess (what the user would write)
  Pose2 actual;         ///< ground truth
  LaserConfig laser;
  /** The sensor's clock is this far ahead (s): a scan taken at time t is stamped t + offset. */
  double clock_offset = 0.0;
  /** What kind of view the generator gave it (RandomBuildingParams::hard_views; "" = an
   * ordinary one); written to ground_truth.yaml for the benchmarks. */
  std::string view;
};

struct PersonConfig {
  std::vector<Point2> waypoints;
  double radius = 0.2;
  double speed = 1.0;
  bool loop = true;         ///< go back and forth (ping-pong) over the waypoints
  double start_time = 0.0;  ///< appears at this time (s)
  double end_time = 1e9;    ///< leaves at this time
};

struct ScenarioConfig {
  std::string name = "scenario";
  World2D world;
  RobotConfig robot;
  std::vector<FixedSensorConfig> sensors;
  std::vector<PersonConfig> people;
  double lead_in = 2.0;   ///< seconds the robot stands still at the start (sensors map meanwhile)
  double lead_out = 1.0;  ///< ... and at the end
};

/** \brief Parses a scenario YAML (schema: config/scenarios/README.md). Relative image paths
 * are resolved against \a base_dir. Throws ConfigError naming the key. */
ScenarioConfig parseScenarioYaml(const std::string& text, const std::string& source,
                                 const std::string& base_dir = ".");
ScenarioConfig loadScenarioYaml(const std::string& path);

/** \brief Adds the occupied pixels of a map_server-style image (PGM/PNG) to \a world as boxes.
 * \param origin world position of the lower-left pixel corner; \param negate as map_server. */
void addOccupancyImage(World2D& world, const std::string& image_path, double resolution,
                       const Point2& origin, double occupied_thresh = 0.65, bool negate = false);

/** \brief A Hokuyo URG-04LX (240 deg, 683 beams, 5.6 m, 10 Hz): the fixed sensors' default. */
LaserConfig defaultFixedLaser();

/** \brief What the simulation emits, in time order. */
struct ScenarioEvent {
  enum Type { kOdometry, kRobotScan, kSensorScan, kGroundTruth } type;
  double t = 0.0;
  Pose2 pose;             ///< kOdometry: odom -> base_link; kGroundTruth: map -> base_link
  int sensor_index = -1;  ///< kSensorScan: index into ScenarioConfig::sensors
  const LaserScan2D* scan = nullptr;  ///< kRobotScan / kSensorScan (valid during the callback)
};

/** \brief The robot's true trajectory: time-parametrised poses along the waypoints. */
class RobotTrajectory {
 public:
  explicit RobotTrajectory(const RobotConfig& cfg, double lead_in = 0.0);
  double duration() const { return segments_.empty() ? lead_in_ : segments_.back().t1; }
  /** \brief Pose at time t (clamped to [0, duration]). \a v, \a w: velocities. */
  Pose2 at(double t, double* v = nullptr, double* w = nullptr) const;
  double length() const { return length_; }

 private:
  struct Seg {
    double t0, t1;
    Pose2 from;
    double dist, dyaw;  ///< one of the two is non-zero
  };
  std::vector<Seg> segments_;
  double lead_in_ = 0.0;
  double length_ = 0.0;
};

/** \brief Position of a person at time t, or false when not present. */
bool personAt(const PersonConfig& p, double t, Point2& out);

struct SimulationStats {
  size_t odometry = 0, robot_scans = 0, sensor_scans = 0, ground_truth = 0;
  double duration = 0.0, robot_path_length = 0.0;
};

/** \brief Runs the scenario: deterministic per seed. */
SimulationStats simulate(const ScenarioConfig& cfg, uint64_t seed,
                         const std::function<void(const ScenarioEvent&)>& sink);

/** \brief Parameters of the random-building generator (benchmarks, scaling). */
struct RandomBuildingParams {
  int sensors = 4;
  double cell = 8.0;  ///< corridor lattice spacing (m); blocks between corridors
  double corridor_width = 2.2;
  int blocks_x = 0, blocks_y = 0;  ///< 0 = chosen from the number of sensors
  int clutter_per_block = 3;       ///< boxes and pillars along the corridors
  int people = 4;
  double guess_error_xy = 1.0;      ///< initial guesses off by up to this (m) ...
  double guess_error_yaw_deg = 10;  ///< ... and this (deg), uniformly
  double robot_laser_rate = 20.0;
  double sensor_rate = 10.0;
  /** The no-guess issue's hard views, given to the sensors in turn (sensor k gets
   * kHardViews[k % 6]): an ordinary view; a plain corridor (mid-way along a block, no door niche
   * or clutter in range, its range_max 2.6 m so that no crossing is in view); a room inside a
   * block seen through its 0.9 m door; a sparse view (in a hall where a block would be: a
   * pillar and a short wall in its 3.0 m range); a low mount (0.45 m beside the robot's path:
   * the robot's body fills much of its view when it passes); a clock 80 ms ahead. */
  bool hard_views = false;
};

/** The view names of RandomBuildingParams::hard_views, in the order they are given. */
extern const char* const kHardViews[6];

/** \brief A random office floor: a lattice of corridors around blocks with niches, pillars and
 * cabinets, fixed sensors along the corridors, and a robot tour that passes every sensor. */
ScenarioConfig generateRandomBuilding(const RandomBuildingParams& p, uint64_t seed);

/** \brief Writes the scenario's sensors YAML (initial guesses), ground_truth.yaml (actual
 * poses) into \a dir; returns the paths. */
void writeScenarioSidecars(const ScenarioConfig& cfg, const std::string& dir);

/** \brief The sensors as the user would configure them (initial guesses). */
std::string sensorsYaml(const ScenarioConfig& cfg);

}  // namespace ispace_mapshare
