#include "ispace_mapshare/sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "ispace_mapshare/io/yaml_util.h"

namespace ispace_mapshare {

using namespace yaml_util;

namespace {

LaserConfig parseLaser(const YAML::Node& n, const std::string& key, const std::string& src,
                       LaserConfig def) {
  if (!n.IsDefined() || n.IsNull()) return def;
  if (!n.IsMap()) throw ConfigError(src, key, "value " + describe(n) + " must be a map");
  checkKeys(n, {"fov_deg", "beams", "range_min", "range_max", "noise", "rate", "dropout"},
            key + ".", src);
  LaserConfig l = def;
  l.spec.fov = deg2rad(getPositive(n, "fov_deg", key + ".fov_deg", src, rad2deg(def.spec.fov)));
  l.spec.beams = getInt(n, "beams", key + ".beams", src, false, def.spec.beams);
  if (l.spec.beams < 2)
    throw ConfigError(src, key + ".beams",
                      "value '" + std::to_string(l.spec.beams) + "' must be >= 2");
  l.spec.range_min = getDouble(n, "range_min", key + ".range_min", src, false, def.spec.range_min);
  l.spec.range_max = getPositive(n, "range_max", key + ".range_max", src, def.spec.range_max);
  if (l.spec.range_min < 0.0 || l.spec.range_min >= l.spec.range_max)
    throw ConfigError(src, key + ".range_min",
                      "value '" + std::to_string(l.spec.range_min) + "' must be in [0, range_max)");
  l.spec.noise_sigma = getDouble(n, "noise", key + ".noise", src, false, def.spec.noise_sigma);
  if (l.spec.noise_sigma < 0.0) throw ConfigError(src, key + ".noise", "must be >= 0");
  l.spec.dropout = getDouble(n, "dropout", key + ".dropout", src, false, def.spec.dropout);
  if (l.spec.dropout < 0.0 || l.spec.dropout > 1.0)
    throw ConfigError(src, key + ".dropout", "must be in [0, 1]");
  l.rate = getPositive(n, "rate", key + ".rate", src, def.rate);
  return l;
}

LaserConfig defaultRobotLaser() {
  LaserConfig l;  // Hokuyo UTM-30LX
  l.spec.fov = deg2rad(270.0);
  l.spec.beams = 1081;
  l.spec.range_min = 0.1;
  l.spec.range_max = 30.0;
  l.spec.noise_sigma = 0.01;
  l.rate = 20.0;
  return l;
}


std::vector<Point2> parsePoints(const YAML::Node& n, const std::string& key,
                                const std::string& src) {
  if (!n.IsDefined() || !n.IsSequence())
    throw ConfigError(src, key, "value " + describe(n) + " must be a list of [x, y]");
  std::vector<Point2> out;
  for (size_t i = 0; i < n.size(); ++i) {
    const auto v = getNumbers(n[i], 2, key + "[" + std::to_string(i) + "]", src);
    out.push_back({v[0], v[1]});
  }
  return out;
}

template <typename F>
void forEach(const YAML::Node& root, const char* name, const std::string& prefix,
             const std::string& src, F f) {
  const YAML::Node n = root[name];
  if (!n.IsDefined() || n.IsNull()) return;
  const std::string key = prefix + name;
  if (!n.IsSequence()) throw ConfigError(src, key, "value " + describe(n) + " must be a list");
  for (size_t i = 0; i < n.size(); ++i) f(n[i], key + "[" + std::to_string(i) + "]");
}

}  // namespace

LaserConfig defaultFixedLaser() {
  LaserConfig l;  // Hokuyo URG-04LX
  l.spec.fov = deg2rad(240.0);
  l.spec.beams = 683;
  l.spec.range_min = 0.02;
  l.spec.range_max = 5.6;
  l.spec.noise_sigma = 0.01;
  l.rate = 10.0;
  return l;
}

void addOccupancyImage(World2D& world, const std::string& path, double res, const Point2& origin,
                       double thresh, bool negate) {
  const cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (img.empty()) throw std::runtime_error("cannot read occupancy image '" + path + "'");
  // map_server: occ = (255 - v) / 255 (or v / 255 when negated); row 0 is the top of the map.
  addOccupiedCells(world, img.cols, img.rows, res, origin, [&](int c, int row_from_bottom) {
    const double v = img.at<uint8_t>(img.rows - 1 - row_from_bottom, c);
    return (negate ? v / 255.0 : (255.0 - v) / 255.0) > thresh;
  });
}

namespace {

void parseWorld(const YAML::Node& root, const std::string& src, const std::string& base_dir,
                ScenarioConfig& c) {
  const YAML::Node w = root["world"];
  if (!w.IsDefined() || !w.IsMap())
    throw ConfigError(
        src, "world",
        "value " + describe(w) + " must be a map of segments/polylines/boxes/circles/images");
  checkKeys(w, {"segments", "polylines", "boxes", "circles", "images"}, "world.", src);
  forEach(w, "segments", "world.", src, [&](const YAML::Node& n, const std::string& k) {
    const auto v = getNumbers(n, 4, k, src);
    c.world.addSegment({v[0], v[1]}, {v[2], v[3]});
  });
  forEach(w, "polylines", "world.", src, [&](const YAML::Node& n, const std::string& k) {
    checkKeys(n, {"points", "closed"}, k + ".", src);
    c.world.addPolyline(parsePoints(n["points"], k + ".points", src),
                        getBool(n, "closed", k + ".closed", src, false));
  });
  forEach(w, "boxes", "world.", src, [&](const YAML::Node& n, const std::string& k) {
    checkKeys(n, {"center", "size", "yaw_deg"}, k + ".", src);
    const auto ctr = getNumbers(n["center"], 2, k + ".center", src);
    const auto size = getNumbers(n["size"], 2, k + ".size", src);
    if (!(size[0] > 0 && size[1] > 0))
      throw ConfigError(src, k + ".size", "both sides must be > 0");
    c.world.addBox(ctr[0], ctr[1], size[0], size[1],
                   deg2rad(getDouble(n, "yaw_deg", k + ".yaw_deg", src, false, 0)));
  });
  forEach(w, "circles", "world.", src, [&](const YAML::Node& n, const std::string& k) {
    checkKeys(n, {"center", "radius"}, k + ".", src);
    const auto ctr = getNumbers(n["center"], 2, k + ".center", src);
    c.world.addCircle({ctr[0], ctr[1]}, getPositive(n, "radius", k + ".radius", src, 0.1));
  });
  forEach(w, "images", "world.", src, [&](const YAML::Node& n, const std::string& k) {
    checkKeys(n, {"file", "resolution", "origin", "occupied_thresh", "negate"}, k + ".", src);
    std::string file = getString(n, "file", k + ".file", src, true, "");
    if (!file.empty() && file[0] != '/') file = base_dir + "/" + file;
    const auto org = getNumbers(n["origin"], 2, k + ".origin", src);
    try {
      addOccupancyImage(c.world, file, getPositive(n, "resolution", k + ".resolution", src, 0.05),
                        {org[0], org[1]},
                        getDouble(n, "occupied_thresh", k + ".occupied_thresh", src, false, 0.65),
                        getBool(n, "negate", k + ".negate", src, false));
    } catch (const std::runtime_error& e) {
      if (dynamic_cast<const ConfigError*>(&e)) throw;
      throw ConfigError(src, k + ".file", e.what());
    }
  });
  if (c.world.segments().empty() && c.world.circles().empty())
    throw ConfigError(src, "world", "the world has no geometry");

}

void parseRobot(const YAML::Node& root, const std::string& src, ScenarioConfig& c) {
  const YAML::Node r = root["robot"];
  if (!r.IsDefined() || !r.IsMap())
    throw ConfigError(src, "robot", "value " + describe(r) + " must be a map");
  checkKeys(r,
            {"start", "waypoints", "speed", "angular_speed_deg", "laser_pose", "laser", "odometry",
             "footprint"},
            "robot.", src);
  RobotConfig& rc = c.robot;
  if (r["start"].IsDefined()) rc.start = getPose(r["start"], "robot.start", src);
  rc.waypoints = parsePoints(r["waypoints"], "robot.waypoints", src);
  if (rc.waypoints.empty())
    throw ConfigError(src, "robot.waypoints", "needs at least one waypoint");
  rc.speed = getPositive(r, "speed", "robot.speed", src, rc.speed);
  rc.angular_speed = deg2rad(getPositive(r, "angular_speed_deg", "robot.angular_speed_deg", src,
                                         rad2deg(rc.angular_speed)));
  if (r["laser_pose"].IsDefined())
    rc.laser_pose = getPose(r["laser_pose"], "robot.laser_pose", src);
  rc.laser = parseLaser(r["laser"], "robot.laser", src, defaultRobotLaser());
  if (r["footprint"].IsDefined()) {
    try {
      rc.footprint = RobotFootprint(parsePoints(r["footprint"], "robot.footprint", src));
    } catch (const std::invalid_argument& e) {
      throw ConfigError(src, "robot.footprint", e.what());
    }
  }
  const YAML::Node o = r["odometry"];
  if (o.IsDefined() && !o.IsNull()) {
    if (!o.IsMap())
      throw ConfigError(src, "robot.odometry", "value " + describe(o) + " must be a map");
    checkKeys(o, {"trans_pct", "rot_deg_per_m", "noise_xy", "noise_yaw_deg", "rate"},
              "robot.odometry.", src);
    rc.odometry.trans_pct =
        getDouble(o, "trans_pct", "robot.odometry.trans_pct", src, false, rc.odometry.trans_pct);
    rc.odometry.rot_deg_per_m = getDouble(o, "rot_deg_per_m", "robot.odometry.rot_deg_per_m", src,
                                          false, rc.odometry.rot_deg_per_m);
    rc.odometry.noise_xy =
        getDouble(o, "noise_xy", "robot.odometry.noise_xy", src, false, rc.odometry.noise_xy);
    rc.odometry.noise_yaw_deg = getDouble(o, "noise_yaw_deg", "robot.odometry.noise_yaw_deg", src,
                                          false, rc.odometry.noise_yaw_deg);
    rc.odometry.rate = getPositive(o, "rate", "robot.odometry.rate", src, rc.odometry.rate);
    if (rc.odometry.noise_xy < 0 || rc.odometry.noise_yaw_deg < 0)
      throw ConfigError(src, "robot.odometry", "noise_xy and noise_yaw_deg must be >= 0");
  }

}

void parseFixedSensors(const YAML::Node& root, const std::string& src, ScenarioConfig& c) {
  const YAML::Node s = root["sensors"];
  const std::vector<SensorConfig> cfgs = parseSensorList(s, src, {"actual", "laser", "clock_offset"});
  for (size_t i = 0; i < cfgs.size(); ++i) {
    const std::string k = "sensors[" + std::to_string(i) + "]";
    FixedSensorConfig f;
    f.config = cfgs[i];
    f.actual = getPose(s[i]["actual"], k + ".actual", src);
    f.laser = parseLaser(s[i]["laser"], k + ".laser", src, defaultFixedLaser());
    f.clock_offset = getDouble(s[i], "clock_offset", k + ".clock_offset", src, false, 0.0);
    if (std::abs(f.clock_offset) > 10.0)
      throw ConfigError(src, k + ".clock_offset", "must be within +-10 s");
    c.sensors.push_back(f);
  }

}

void parsePeople(const YAML::Node& root, const std::string& src, ScenarioConfig& c) {
  forEach(root, "people", "", src, [&](const YAML::Node& n, const std::string& k) {
    checkKeys(n, {"waypoints", "speed", "radius", "loop", "start_time", "end_time"}, k + ".", src);
    PersonConfig p;
    p.waypoints = parsePoints(n["waypoints"], k + ".waypoints", src);
    if (p.waypoints.empty()) throw ConfigError(src, k + ".waypoints", "needs at least one point");
    p.radius = getPositive(n, "radius", k + ".radius", src, p.radius);
    p.speed = getPositive(n, "speed", k + ".speed", src, p.speed);
    p.loop = getBool(n, "loop", k + ".loop", src, p.loop);
    p.start_time = getDouble(n, "start_time", k + ".start_time", src, false, p.start_time);
    p.end_time = getDouble(n, "end_time", k + ".end_time", src, false, p.end_time);
    c.people.push_back(p);
  });
}

}  // namespace

ScenarioConfig parseScenarioYaml(const std::string& text, const std::string& src,
                                 const std::string& base_dir) {
  const YAML::Node root = load(text, src);
  if (!root.IsMap())
    throw ConfigError(src, "(root)", "a scenario must be a map with world, robot and sensors");
  checkKeys(root, {"name", "lead_in", "lead_out", "world", "robot", "sensors", "people"}, "", src);
  ScenarioConfig c;
  c.name = getString(root, "name", "name", src, false, "scenario");
  c.lead_in = getDouble(root, "lead_in", "lead_in", src, false, c.lead_in);
  c.lead_out = getDouble(root, "lead_out", "lead_out", src, false, c.lead_out);
  if (c.lead_in < 0 || c.lead_out < 0)
    throw ConfigError(src, "lead_in", "lead_in and lead_out must be >= 0");
  parseWorld(root, src, base_dir, c);
  parseRobot(root, src, c);
  parseFixedSensors(root, src, c);
  parsePeople(root, src, c);
  return c;
}

ScenarioConfig loadScenarioYaml(const std::string& path) {
  const std::string text = readConfigFile(path);
  const auto slash = path.find_last_of('/');
  return parseScenarioYaml(text, path, slash == std::string::npos ? "." : path.substr(0, slash));
}

RobotTrajectory::RobotTrajectory(const RobotConfig& cfg, double lead_in) : lead_in_(lead_in) {
  Pose2 cur = cfg.start;
  double t = lead_in;
  for (const Point2& wp : cfg.waypoints) {
    const double dx = wp.x - cur.x, dy = wp.y - cur.y;
    const double d = std::hypot(dx, dy);
    if (d < 1e-9) continue;
    const double dyaw = wrapAngle(std::atan2(dy, dx) - cur.yaw);
    if (std::fabs(dyaw) > 1e-9) {
      const double dt = std::fabs(dyaw) / cfg.angular_speed;
      segments_.push_back({t, t + dt, cur, 0.0, dyaw});
      t += dt;
      cur.yaw = wrapAngle(cur.yaw + dyaw);
    }
    const double dt = d / cfg.speed;
    segments_.push_back({t, t + dt, cur, d, 0.0});
    t += dt;
    cur = {wp.x, wp.y, cur.yaw};
    length_ += d;
  }
  if (segments_.empty()) segments_.push_back({lead_in, lead_in, cfg.start, 0.0, 0.0});
}

Pose2 RobotTrajectory::at(double t, double* v, double* w) const {
  if (v) *v = 0.0;
  if (w) *w = 0.0;
  if (t <= segments_.front().t0) return segments_.front().from;
  for (const Seg& s : segments_) {
    if (t > s.t1) continue;
    const double dt = s.t1 - s.t0;
    const double a = dt > 0 ? (t - s.t0) / dt : 1.0;
    if (v && dt > 0) *v = s.dist / dt;
    if (w && dt > 0) *w = s.dyaw / dt;
    return {s.from.x + a * s.dist * std::cos(s.from.yaw),
            s.from.y + a * s.dist * std::sin(s.from.yaw), wrapAngle(s.from.yaw + a * s.dyaw)};
  }
  const Seg& s = segments_.back();
  return {s.from.x + s.dist * std::cos(s.from.yaw), s.from.y + s.dist * std::sin(s.from.yaw),
          wrapAngle(s.from.yaw + s.dyaw)};
}

bool personAt(const PersonConfig& p, double t, Point2& out) {
  if (t < p.start_time || t > p.end_time || p.waypoints.empty()) return false;
  if (p.waypoints.size() == 1) {
    out = p.waypoints[0];
    return true;
  }
  std::vector<double> cum{0.0};
  for (size_t i = 1; i < p.waypoints.size(); ++i)
    cum.push_back(cum.back() + std::sqrt(dist2(p.waypoints[i - 1], p.waypoints[i])));
  const double L = cum.back();
  if (L <= 0) {
    out = p.waypoints[0];
    return true;
  }
  double s = (t - p.start_time) * p.speed;
  if (p.loop) {
    s = std::fmod(s, 2.0 * L);
    if (s > L) s = 2.0 * L - s;  // ping-pong
  } else if (s > L) {
    return false;  // walked off the end: gone
  }
  const size_t i =
      std::min<size_t>(std::upper_bound(cum.begin(), cum.end(), s) - cum.begin(), cum.size() - 1);
  const double a = (s - cum[i - 1]) / std::max(1e-12, cum[i] - cum[i - 1]);
  out = {p.waypoints[i - 1].x + a * (p.waypoints[i].x - p.waypoints[i - 1].x),
         p.waypoints[i - 1].y + a * (p.waypoints[i].y - p.waypoints[i - 1].y)};
  return true;
}

namespace {

struct Tick {
  double t;
  int kind;  ///< 0 odometry, 1 robot scan, 2 sensor scan
  int idx;
};

/** Every event of the run in time order: odometry, robot scans, unsynchronised sensors. */
std::vector<Tick> scheduleTicks(const ScenarioConfig& cfg, double T) {
  std::vector<Tick> ticks;
  auto addStream = [&](double rate, int kind, int idx, double phase) {
    const double dt = 1.0 / rate;
    for (double t = phase; t <= T + 1e-9; t += dt) ticks.push_back({t, kind, idx});
  };
  addStream(cfg.robot.odometry.rate, 0, 0, 0.0);
  addStream(cfg.robot.laser.rate, 1, 0, 0.5 / cfg.robot.laser.rate);
  for (size_t i = 0; i < cfg.sensors.size(); ++i)
    addStream(cfg.sensors[i].laser.rate, 2, static_cast<int>(i),
              (0.37 + 0.13 * i) / cfg.sensors[i].laser.rate);
  std::stable_sort(ticks.begin(), ticks.end(),
                   [](const Tick& a, const Tick& b) { return a.t < b.t; });
  return ticks;
}

/** The odometry's reading of the true motion \a rel: scale error, heading drift per metre,
 * noise while moving, mid-point integration of a differential drive. */
Pose2 odometryIncrement(const OdometryConfig& oc, const Pose2& rel, std::mt19937_64& rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const double d = std::hypot(rel.x, rel.y) * (rel.x < 0 ? -1.0 : 1.0);
  const bool moving = std::fabs(d) > 1e-9 || std::fabs(rel.yaw) > 1e-9;
  double d_odo = d * (1.0 + oc.trans_pct / 100.0);
  double yaw_odo = rel.yaw + deg2rad(oc.rot_deg_per_m) * std::fabs(d);
  if (moving) {
    d_odo += oc.noise_xy * n01(rng);
    yaw_odo += deg2rad(oc.noise_yaw_deg) * n01(rng);
  }
  return {d_odo * std::cos(0.5 * yaw_odo), d_odo * std::sin(0.5 * yaw_odo), yaw_odo};
}

}  // namespace

SimulationStats simulate(const ScenarioConfig& cfg, uint64_t seed,
                         const std::function<void(const ScenarioEvent&)>& sink) {
  const RobotTrajectory traj(cfg.robot, cfg.lead_in);
  const double T = traj.duration() + cfg.lead_out;
  SimulationStats st;
  st.duration = T;
  st.robot_path_length = traj.length();

  // Independent streams so that, e.g., adding a sensor does not change the robot's noise.
  std::mt19937_64 rng_odom(seed * 1000003ULL + 1), rng_robot(seed * 1000003ULL + 2);
  std::vector<std::mt19937_64> rng_sensor;
  for (size_t i = 0; i < cfg.sensors.size(); ++i)
    rng_sensor.emplace_back(seed * 1000003ULL + 100 + i);

  const std::vector<Tick> ticks = scheduleTicks(cfg, T);

  const OdometryConfig& oc = cfg.robot.odometry;
  Pose2 odom;  // odom frame = where the robot started
  Pose2 last_true = traj.at(0.0);
  std::vector<Circle> people;
  std::vector<Segment> body;
  auto peopleAt = [&](double t) {
    people.clear();
    for (const auto& p : cfg.people) {
      Point2 c;
      if (personAt(p, t, c)) people.push_back({c, p.radius});
    }
  };
  ScenarioEvent ev;
  for (const Tick& k : ticks) {
    ev = ScenarioEvent{};
    ev.t = k.t;
    if (k.kind == 0) {
      const Pose2 cur = traj.at(k.t);
      const Pose2 rel = last_true.inverse().compose(cur);
      last_true = cur;
      odom = odom.compose(odometryIncrement(oc, rel, rng_odom));
      ev.type = ScenarioEvent::kOdometry;
      ev.pose = odom;
      sink(ev);
      ++st.odometry;
    } else if (k.kind == 1) {
      const Pose2 gt = traj.at(k.t);
      peopleAt(k.t);
      const LaserScan2D scan = simulateScan(cfg.world, gt.compose(cfg.robot.laser_pose),
                                            cfg.robot.laser.spec, &rng_robot, k.t, &people);
      ScenarioEvent g;
      g.type = ScenarioEvent::kGroundTruth;
      g.t = k.t;
      g.pose = gt;
      sink(g);
      ++st.ground_truth;
      ev.type = ScenarioEvent::kRobotScan;
      ev.scan = &scan;
      sink(ev);
      ++st.robot_scans;
    } else {
      const FixedSensorConfig& s = cfg.sensors[k.idx];
      peopleAt(k.t);
      // The robot is seen by the fixed sensors too: its footprint at its true pose.
      const Pose2 robot = traj.at(k.t);
      body = outlineAt(robot, cfg.robot.footprint.polygon());
      const LaserScan2D scan = simulateScan(cfg.world, s.actual, s.laser.spec, &rng_sensor[k.idx],
                                            k.t + s.clock_offset, &people, &body);
      ev.type = ScenarioEvent::kSensorScan;
      ev.sensor_index = k.idx;
      ev.scan = &scan;
      sink(ev);
      ++st.sensor_scans;
    }
  }
  return st;
}

std::string sensorsYaml(const ScenarioConfig& cfg) {
  std::ostringstream o;
  o << std::setprecision(10);
  o << "# Fixed sensors of scenario '" << cfg.name
    << "' with their initial guesses (map frame, m and deg).\n";
  o << "sensors:" << (cfg.sensors.empty() ? " []" : "") << "\n";
  for (const auto& s : cfg.sensors) {
    const SensorConfig& c = s.config;
    o << "  - id: " << c.id << "\n    frame: " << c.frame << "\n    scan_topic: " << c.scan_topic
      << "\n";
    if (c.has_initial_pose)
      o << "    initial_pose: {x: " << c.initial_pose.x << ", y: " << c.initial_pose.y
        << ", yaw_deg: " << rad2deg(c.initial_pose.yaw) << "}\n";
    o << "    initial_sigma: {xy: " << c.sigma_xy << ", yaw_deg: " << rad2deg(c.sigma_yaw) << "}\n";
    if (c.monitoring_range > 0) o << "    monitoring_range: " << c.monitoring_range << "\n";
  }
  return o.str();
}

void writeScenarioSidecars(const ScenarioConfig& cfg, const std::string& dir) {
  writeFileAtomic(dir + "/sensors.yaml", sensorsYaml(cfg));
  std::ostringstream o;
  o << std::setprecision(10);
  o << "# Ground truth of scenario '" << cfg.name
    << "': actual sensor poses (map frame, m and deg).\n";
  o << "sensors:" << (cfg.sensors.empty() ? " []" : "") << "\n";
  for (const auto& s : cfg.sensors)
    o << "  - {id: " << s.config.id << ", pose: {x: " << s.actual.x << ", y: " << s.actual.y
      << ", yaw_deg: " << rad2deg(s.actual.yaw) << "}"
      << (s.clock_offset != 0.0 ? ", clock_offset: " + std::to_string(s.clock_offset) : "")
      << (s.view.empty() ? "" : ", view: " + s.view) << "}\n";
  writeFileAtomic(dir + "/ground_truth.yaml", o.str());
}

namespace {

/** What the hard views change in a random building: rooms carved into blocks, blocks left out
 * (halls), places where no niche or clutter may be (the plain corridors' ranges), the sensors
 * beside the robot's path (people keep away from them). */
struct BuildingLayout {
  struct Room {
    int i, j, side;
    double pos;  ///< where the door starts along the side (m)
  };
  std::vector<Room> rooms;
  std::vector<std::pair<int, int>> halls;
  std::vector<std::pair<Point2, double>> quiet;
  std::vector<Point2> low;
  bool hall(int i, int j) const {
    return std::find(halls.begin(), halls.end(), std::make_pair(i, j)) != halls.end();
  }
  bool room(int i, int j) const {
    return std::any_of(rooms.begin(), rooms.end(),
                       [&](const Room& r) { return r.i == i && r.j == j; });
  }
  /** Whether segment a-b keeps clear of every quiet place. */
  bool clear(const Point2& a, const Point2& b) const {
    return std::none_of(quiet.begin(), quiet.end(), [&](const auto& qr) {
      return segmentDistance(a, b, qr.first) < qr.second;
    });
  }
  /** The distance from \a q to segment a-b. */
  static double segmentDistance(const Point2& a, const Point2& b, const Point2& q) {
    const double dx = b.x - a.x, dy = b.y - a.y, l2 = dx * dx + dy * dy;
    const double t = l2 > 0 ? std::clamp(((q.x - a.x) * dx + (q.y - a.y) * dy) / l2, 0.0, 1.0) : 0.0;
    return std::hypot(a.x + t * dx - q.x, a.y + t * dy - q.y);
  }
};

/** Side k (0 bottom, 1 right, 2 top, 3 left, counter-clockwise) of block (i, j): its start,
 * direction, length and inward normal; the corridor runs along it outside. */
struct BlockSide {
  Point2 a, u, n;
  double len;
  Point2 at(double t, double depth = 0.0) const {
    return {a.x + u.x * t + n.x * depth, a.y + u.y * t + n.y * depth};
  }
};

BlockSide blockSide(const RandomBuildingParams& p, int i, int j, int k) {
  const double L = p.cell, hw = 0.5 * p.corridor_width;
  const double x0 = i * L + hw, x1 = (i + 1) * L - hw, y0 = j * L + hw, y1 = (j + 1) * L - hw;
  const Point2 corner[4] = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
  const Point2 inward[4] = {{0, 1}, {-1, 0}, {0, -1}, {1, 0}};
  const Point2 a = corner[k], b = corner[(k + 1) % 4];
  const double len = std::sqrt(dist2(a, b));
  return {a, {(b.x - a.x) / len, (b.y - a.y) / len}, inward[k], len};
}

/** The block across the corridor from side k of block (i, j), or (-1, -1) (the outer wall). */
std::pair<int, int> blockAcross(int nx, int ny, int i, int j, int k) {
  const int di = k == 1 ? 1 : k == 3 ? -1 : 0, dj = k == 2 ? 1 : k == 0 ? -1 : 0;
  const int ai = i + di, aj = j + dj;
  return ai >= 0 && aj >= 0 && ai < nx && aj < ny ? std::make_pair(ai, aj) : std::make_pair(-1, -1);
}

constexpr double kRoomDepth = 2.6, kRoomWall = 0.1, kRoomSide = 1.2, kDoor = 0.9;

/** A hard view for sensor \a f (RandomBuildingParams::hard_views): its pose, laser and the
 * layout's rooms, halls and quiet places. False when the building has no room left for it
 * (the sensor then keeps the ordinary view it was given). */
bool placeHardView(const RandomBuildingParams& p, int nx, int ny, const std::string& view,
                   std::mt19937_64& rng, BuildingLayout& lay, FixedSensorConfig& f) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double L = p.cell, hw = 0.5 * p.corridor_width;
  const double jitter = deg2rad(30.0) * (u(rng) - 0.5);
  for (int attempt = 0; attempt < 50; ++attempt) {
    const int i = static_cast<int>(u(rng) * nx), j = static_cast<int>(u(rng) * ny);
    const int k = static_cast<int>(u(rng) * 4) % 4;
    const BlockSide s = blockSide(p, i, j, k);
    const double out_yaw = std::atan2(-s.n.y, -s.n.x);  // facing the corridor
    if (view == "plain_corridor") {
      const auto across = blockAcross(nx, ny, i, j, k);
      if (lay.hall(i, j) || (across.first >= 0 && lay.hall(across.first, across.second)))
        continue;
      const Point2 q = s.at(0.5 * s.len, -0.3);
      f.laser.spec.range_max = 2.6;
      const double r = f.laser.spec.range_max + 0.6;
      // A door already there (a room) would be a feature in view.
      const bool door_near = std::any_of(lay.rooms.begin(), lay.rooms.end(), [&](const auto& rm) {
        const BlockSide rs = blockSide(p, rm.i, rm.j, rm.side);
        return BuildingLayout::segmentDistance(rs.at(rm.pos), rs.at(rm.pos + kDoor), q) < r;
      });
      if (door_near) continue;
      f.actual = {q.x, q.y, wrapAngle(out_yaw + jitter)};
      lay.quiet.push_back({q, r});
      return true;
    }
    if (view == "room") {
      if (lay.hall(i, j) || lay.room(i, j)) continue;
      const double lo = kRoomSide + 0.3, hi = s.len - kDoor - kRoomSide - 0.3;
      const double pos = lo + u(rng) * (hi - lo);
      if (!lay.clear(s.at(pos - kRoomSide), s.at(pos + kDoor + kRoomSide))) continue;
      lay.rooms.push_back({i, j, k, pos});
      const Point2 q = s.at(pos + 0.5 * kDoor, kRoomDepth - 0.35);
      f.actual = {q.x, q.y, wrapAngle(out_yaw + 0.5 * jitter)};
      return true;
    }
    if (view == "sparse") {
      if (lay.hall(i, j) || lay.room(i, j)) continue;
      // Too near a plain corridor: its wall would go.
      bool quiet_near = false;
      for (const auto& [q, r] : lay.quiet)
        quiet_near = quiet_near || (q.x > i * L - hw - r && q.x < (i + 1) * L + hw + r &&
                                    q.y > j * L - hw - r && q.y < (j + 1) * L + hw + r);
      if (quiet_near) continue;
      lay.halls.push_back({i, j});
      // In the hall, 2.5 m from the corridor's centre line; nothing but a pillar and a short
      // wall within its range (the walls across the corridor are 3.6 m away).
      const Point2 q = s.at(0.5 * s.len, 0.5 * s.len - 1.5);
      f.laser.spec.range_max = 3.0;
      f.actual = {q.x, q.y, wrapAngle(out_yaw + jitter)};
      return true;
    }
    if (view == "low_mount") {
      // Beside the robot's path (the corridor's centre line), mid-way along a block.
      const Point2 q = s.at(0.5 * s.len + (u(rng) - 0.5) * 2.0, -(hw - 0.45));
      f.actual = {q.x, q.y, wrapAngle(std::atan2(s.n.y, s.n.x) + jitter)};  // facing the block
      lay.low.push_back(q);
      return true;
    }
  }
  return false;
}

/** The pillar and short wall of each sparse view's hall. */
void addHallFeatures(ScenarioConfig& c) {
  for (const auto& f : c.sensors) {
    if (f.view != "sparse") continue;
    const double cy = std::cos(f.actual.yaw), sy = std::sin(f.actual.yaw);
    const Point2 side{-sy, cy};  // left of the sensor's heading
    c.world.addCircle({f.actual.x + 1.2 * side.x, f.actual.y + 1.2 * side.y}, 0.2);
    c.world.addSegment({f.actual.x - 1.8 * side.x + 0.7 * cy, f.actual.y - 1.8 * side.y + 0.7 * sy},
                         {f.actual.x - 0.8 * side.x + 0.7 * cy, f.actual.y - 0.8 * side.y + 0.7 * sy});
  }
}

// Sensors along the corridors, against a wall, looking across; with hard views, some of them
// in the places placeHardView finds.
void placeRandomSensors(const RandomBuildingParams& p, int nx, int ny, std::mt19937_64& rng,
                        ScenarioConfig& c, BuildingLayout& lay) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double L = p.cell, hw = 0.5 * p.corridor_width;
  // The sparse views first: a hall must not take a wall that another view relies on.
  std::vector<int> order;
  for (int s = 0; s < p.sensors; ++s)
    if (p.hard_views && std::string(kHardViews[s % 6]) == "sparse") order.push_back(s);
  for (int s = 0; s < p.sensors; ++s)
    if (!p.hard_views || std::string(kHardViews[s % 6]) != "sparse") order.push_back(s);
  c.sensors.resize(static_cast<size_t>(p.sensors));
  for (int s : order) {
    FixedSensorConfig f;
    f.laser = defaultFixedLaser();
    f.laser.rate = p.sensor_rate;
    const bool horizontal = u(rng) < 0.5;
    const double along = (0.15 + 0.7 * u(rng)) * L;
    const double off = (hw - 0.3) * (u(rng) < 0.5 ? -1.0 : 1.0);
    if (horizontal) {
      const int i = static_cast<int>(u(rng) * nx), j = static_cast<int>(u(rng) * (ny + 1));
      f.actual = {i * L + along, j * L + off, off > 0 ? -kPi / 2 : kPi / 2};
    } else {
      const int i = static_cast<int>(u(rng) * (nx + 1)), j = static_cast<int>(u(rng) * ny);
      f.actual = {i * L + off, j * L + along, off > 0 ? kPi : 0.0};
    }
    f.actual.yaw = wrapAngle(f.actual.yaw + deg2rad(40.0) * (u(rng) - 0.5));
    if (p.hard_views) {
      const std::string view = kHardViews[s % 6];
      if (view == "clock_80ms") {
        f.clock_offset = 0.08;
        f.view = view;
      } else if (!view.empty() && placeHardView(p, nx, ny, view, rng, lay, f)) {
        f.view = view;
      }
    }
    SensorConfig& sc = f.config;
    sc.id = s;
    sc.frame = "sensor_" + std::to_string(s);
    sc.scan_topic = "/" + sc.frame + "/scan";
    sc.has_initial_pose = true;
    const double r = p.guess_error_xy * u(rng), a = 2 * kPi * u(rng);
    sc.initial_pose = {f.actual.x + r * std::cos(a), f.actual.y + r * std::sin(a),
                       wrapAngle(f.actual.yaw + deg2rad(p.guess_error_yaw_deg) * (2 * u(rng) - 1))};
    sc.sigma_xy = std::max(0.3, p.guess_error_xy);
    sc.sigma_yaw = deg2rad(std::max(5.0, p.guess_error_yaw_deg));
    sc.monitoring_range = 5.0;
    c.sensors[static_cast<size_t>(s)] = f;
  }
}

void addRandomBlocks(const RandomBuildingParams& p, int nx, int ny, std::mt19937_64& rng,
                     const BuildingLayout& lay, ScenarioConfig& c) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double L = p.cell, hw = 0.5 * p.corridor_width;
  // Corridor centre lines at x = i * L (i = 0..nx), y = j * L (j = 0..ny).
  // Outer walls, then the blocks (buildings between corridors) with random niches.
  c.world.addPolyline(
      {{-hw, -hw}, {nx * L + hw, -hw}, {nx * L + hw, ny * L + hw}, {-hw, ny * L + hw}}, true);
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j) {
      if (lay.hall(i, j)) continue;  // a hall: no block, no clutter
      const double x0 = i * L + hw, x1 = (i + 1) * L - hw, y0 = j * L + hw, y1 = (j + 1) * L - hw;
      // A block outline with one door niche per side (0.9 m wide, 0.3 m deep) at random places
      // (none where a plain corridor must stay plain), or the door of a room.
      std::vector<Point2> poly;
      for (int k = 0; k < 4; ++k) {
        const BlockSide s = blockSide(p, i, j, k);
        poly.push_back(s.a);
        const auto room = std::find_if(lay.rooms.begin(), lay.rooms.end(), [&](const auto& r) {
          return r.i == i && r.j == j && r.side == k;
        });
        if (room != lay.rooms.end()) {
          const double a = room->pos, b = a + kDoor, w = kRoomWall, d = kRoomDepth;
          for (const Point2& q : {s.at(a), s.at(a, w), s.at(a - kRoomSide, w), s.at(a - kRoomSide, d),
                                  s.at(b + kRoomSide, d), s.at(b + kRoomSide, w), s.at(b, w), s.at(b)})
            poly.push_back(q);
          continue;
        }
        for (int attempt = 0; attempt < 20; ++attempt) {
          const double pos = 1.0 + u(rng) * (s.len - 2.9);
          if (!lay.clear(s.at(pos), s.at(pos + kDoor))) continue;
          for (const Point2& q : {s.at(pos), s.at(pos, 0.3), s.at(pos + kDoor, 0.3), s.at(pos + kDoor)})
            poly.push_back(q);
          break;
        }
      }
      c.world.addPolyline(poly, true);
      // Clutter against the block walls: cabinets and pillars, leaving the corridor passable.
      for (int k = 0; k < p.clutter_per_block; ++k) {
        const int s = static_cast<int>(u(rng) * 4);
        const double a = 0.15 + 0.7 * u(rng);
        Point2 q;
        if (s == 0)
          q = {x0 + a * (x1 - x0), y0 - 0.25};
        else if (s == 1)
          q = {x1 + 0.25, y0 + a * (y1 - y0)};
        else if (s == 2)
          q = {x0 + a * (x1 - x0), y1 + 0.25};
        else
          q = {x0 - 0.25, y0 + a * (y1 - y0)};
        bool near_sensor = false;
        for (const auto& f : c.sensors)
          near_sensor = near_sensor || std::hypot(f.actual.x - q.x, f.actual.y - q.y) < 1.5;
        if (near_sensor || !lay.clear(q, q)) continue;  // keep every sensor's view open
        if (u(rng) < 0.5)
          c.world.addCircle(q, 0.15 + 0.1 * u(rng));
        else
          c.world.addBox(q.x, q.y, (s % 2 == 0) ? 0.8 : 0.4, (s % 2 == 0) ? 0.4 : 0.8);
      }
    }
}

void serpentineTour(const RandomBuildingParams& p, int nx, int ny, ScenarioConfig& c) {
  const double L = p.cell;
  // Robot tour: serpentine along the horizontal corridors, then back along x = 0.
  c.robot.start = {0.0, 0.0, 0.0};
  for (int j = 0; j <= ny; ++j) {
    const bool right = j % 2 == 0;
    if (j > 0) c.robot.waypoints.push_back({right ? 0.0 : nx * L, j * L});
    c.robot.waypoints.push_back({right ? nx * L : 0.0, j * L});
  }
  // Visit the vertical corridors too: up and down each x = i * L.
  const bool at_right = ny % 2 == 0;
  for (int k = 0; k <= nx; ++k) {
    const int i = at_right ? nx - k : k;
    const double y_from = (k % 2 == 0) ? ny * L : 0.0, y_to = (k % 2 == 0) ? 0.0 : ny * L;
    c.robot.waypoints.push_back({i * L, y_from});
    c.robot.waypoints.push_back({i * L, y_to});
  }
}

void addRandomPeople(const RandomBuildingParams& p, int nx, int ny, std::mt19937_64& rng,
                     ScenarioConfig& c) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double L = p.cell, hw = 0.5 * p.corridor_width;
  // People walking along random corridors.
  for (int k = 0; k < p.people; ++k) {
    PersonConfig pc;
    const bool horizontal = u(rng) < 0.5;
    const double off = (hw - 0.6) * (2 * u(rng) - 1);
    if (horizontal) {
      const double y = static_cast<int>(u(rng) * (ny + 1)) * L + off;
      pc.waypoints = {{0.0, y}, {nx * L, y}};
    } else {
      const double x = static_cast<int>(u(rng) * (nx + 1)) * L + off;
      pc.waypoints = {{x, 0.0}, {x, ny * L}};
    }
    pc.speed = 0.6 + 0.6 * u(rng);
    pc.radius = 0.18 + 0.07 * u(rng);
    pc.start_time = 5.0 * u(rng);
    c.people.push_back(pc);
  }
}

/** A person walking within 0.5 m of a low-mounted sensor would walk through it: moved to the
 * corridor's other side. */
void keepPeopleOffLowMounts(const RandomBuildingParams& p, const BuildingLayout& lay,
                            ScenarioConfig& c) {
  for (auto& pc : c.people)
    for (const Point2& q : lay.low) {
      const bool horizontal = pc.waypoints.front().y == pc.waypoints.back().y;
      double& v = horizontal ? pc.waypoints[0].y : pc.waypoints[0].x;
      const double sv = horizontal ? q.y : q.x;
      if (std::abs(v - sv) >= 0.5) continue;
      const double centre = std::round(v / p.cell) * p.cell;
      v = centre - (sv > centre ? 0.4 : -0.4);
      (horizontal ? pc.waypoints[1].y : pc.waypoints[1].x) = v;
    }
}

}  // namespace

const char* const kHardViews[6] = {"", "plain_corridor", "room", "sparse", "low_mount",
                                   "clock_80ms"};

ScenarioConfig generateRandomBuilding(const RandomBuildingParams& p, uint64_t seed) {
  if (p.sensors < 1 || p.cell <= p.corridor_width + 1.0)
    throw std::invalid_argument(
        "generateRandomBuilding: need sensors >= 1 and cell > corridor_width + 1");
  std::mt19937_64 rng(seed);
  ScenarioConfig c;
  c.name = "random_building_" + std::to_string(p.sensors) + "_" + std::to_string(seed);
  // Lattice of corridors: nx x ny blocks, about 2 sensors per block edge.
  int nx = p.blocks_x, ny = p.blocks_y;
  if (nx <= 0 || ny <= 0) {
    const int blocks = std::max(1, (p.sensors + 3) / 4);
    nx = std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(blocks)))));
    ny = std::max(1, (blocks + nx - 1) / nx);
  }
  BuildingLayout lay;
  placeRandomSensors(p, nx, ny, rng, c, lay);
  addRandomBlocks(p, nx, ny, rng, lay, c);
  addHallFeatures(c);
  serpentineTour(p, nx, ny, c);
  c.robot.laser = defaultRobotLaser();
  c.robot.laser.rate = p.robot_laser_rate;
  addRandomPeople(p, nx, ny, rng, c);
  keepPeopleOffLowMounts(p, lay, c);
  return c;
}

}  // namespace ispace_mapshare
