#include "ispace_mapshare/io/carmen_log.h"

#include <zlib.h>

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "ispace_mapshare/io/calibration.h"

namespace ispace_mapshare {

bool CarmenLog::odometryEqualsLaserPose() const {
  if (scans.empty()) return false;
  for (const auto& s : scans)
    if (s.has_laser_offset || s.robot_pose.x != s.laser_pose.x ||
        s.robot_pose.y != s.laser_pose.y || s.robot_pose.yaw != s.laser_pose.yaw)
      return false;
  return true;
}

namespace {

/** Whitespace-separated words of one line, read as numbers on demand with the line's context. */
class Fields {
 public:
  Fields(const std::string& line, const std::string& where) : where_(where) {
    std::istringstream ss(line);
    for (std::string w; ss >> w;) w_.push_back(w);
  }
  size_t size() const { return w_.size(); }
  const std::string& word(size_t i) const { return w_.at(i); }
  double number(size_t i) const {
    if (i >= w_.size())
      throw ConfigError(where_, w_[0], "too few fields (" + std::to_string(w_.size()) + ")");
    char* end = nullptr;
    const double v = std::strtod(w_[i].c_str(), &end);
    if (end == w_[i].c_str() || *end != '\0' || !std::isfinite(v))
      throw ConfigError(where_, w_[0],
                        "field " + std::to_string(i) + " '" + w_[i] + "' is not a finite number");
    return v;
  }
  size_t count(size_t i, size_t max) const {
    const double v = number(i);
    if (v < 0 || v > static_cast<double>(max) || v != std::floor(v))
      throw ConfigError(where_, w_[0],
                        "field " + std::to_string(i) + " '" + w_[i] + "' is not a count in 0.." +
                            std::to_string(max));
    return static_cast<size_t>(v);
  }
  const std::string& where() const { return where_; }

 private:
  std::string where_;
  std::vector<std::string> w_;
};

Pose2 pose(const Fields& f, size_t i) {
  return {f.number(i), f.number(i + 1), wrapAngle(f.number(i + 2))};
}

/** A laser line needs at least two readings (an angle increment, a LaserScan). */
size_t readings(const Fields& f, size_t i) {
  const size_t n = f.count(i, 100000);
  if (n < 2)
    throw ConfigError(f.where(), f.word(0), "needs at least 2 readings, got " + std::to_string(n));
  return n;
}

void parseFlaser(const Fields& f, CarmenLog& log, std::vector<size_t>& pending_angles) {
  const size_t n = readings(f, 1);
  if (f.size() < 2 + n + 7)
    throw ConfigError(
        f.where(), "FLASER",
        "expected " + std::to_string(2 + n + 7) + " fields, got " + std::to_string(f.size()));
  CarmenScan s;
  for (size_t k = 0; k < n; ++k) s.ranges.push_back(static_cast<float>(f.number(2 + k)));
  s.laser_pose = pose(f, 2 + n);
  s.robot_pose = pose(f, 5 + n);
  s.stamp = f.number(8 + n);
  s.odometry_before = log.odometry.size();
  pending_angles.push_back(log.scans.size());  // angles once every PARAM is known
  log.scans.push_back(std::move(s));
}

void parseRobotLaser(const Fields& f, CarmenLog& log) {
  // ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r... m rem...
  //   laser_pose(3) robot_pose(3) tv rv forward_safety side_safety turn_axis ts host logger_ts
  const size_t n = readings(f, 8);
  const size_t m = f.count(9 + n, 100000);
  const size_t p = 10 + n + m;
  if (f.size() < p + 12)
    throw ConfigError(
        f.where(), "ROBOTLASER1",
        "expected " + std::to_string(p + 12) + " fields, got " + std::to_string(f.size()));
  CarmenScan s;
  s.angle_min = f.number(2);
  s.angle_increment = f.number(4);
  s.max_range = f.number(5);
  for (size_t k = 0; k < n; ++k) s.ranges.push_back(static_cast<float>(f.number(9 + k)));
  s.laser_pose = pose(f, p);
  s.robot_pose = pose(f, p + 3);
  s.stamp = f.number(p + 11);
  s.has_laser_offset = true;
  s.odometry_before = log.odometry.size();
  log.scans.push_back(std::move(s));
}

}  // namespace

std::vector<Pose2> recoverLogOdometry(const CarmenLog& log, std::vector<bool>* measured,
                                      std::string* why) {
  const auto fail = [why](const std::string& reason) {
    if (why) *why = reason;
    return std::vector<Pose2>{};
  };
  const std::vector<CarmenOdom>& od = log.odometry;
  if (log.scans.empty() || od.empty()) return fail("the log has no ODOM line");
  // The chain: each stamped line's pose in the frame of the first stamped one.
  std::vector<Pose2> chain(od.size());
  std::vector<bool> stamped(od.size());
  int prev = -1, anchor = -1;
  for (size_t i = 0; i < od.size(); ++i) {
    stamped[i] = od[i].stamp != 0.0;
    if (!stamped[i]) {
      anchor = static_cast<int>(i);
      continue;
    }
    if (prev < 0)
      chain[i] = Pose2{};
    else  // across an anchor the odometry restarted at the scan's pose (the previous line's time)
      chain[i] = chain[prev].compose(
          od[anchor > prev ? anchor : prev].pose.inverse().compose(od[i].pose));
    prev = static_cast<int>(i);
  }
  size_t anchored = 0, near = 0;
  std::vector<Pose2> out;
  std::vector<bool> fresh, anchors;
  for (const CarmenScan& s : log.scans) {
    const size_t b = s.odometry_before;
    anchors.push_back(b < od.size() && !stamped[b]);
    anchored += anchors.back();
    int last = -1;
    for (size_t i = b; i-- > 0;)
      if (stamped[i]) {
        last = static_cast<int>(i);
        break;
      }
    if (last < 0)  // before the first stamped line: the first one
      for (size_t i = b; i < od.size() && last < 0; ++i)
        if (stamped[i]) last = static_cast<int>(i);
    if (last < 0) return fail("the log has no stamped ODOM line");
    fresh.push_back(std::fabs(od[last].stamp - s.stamp) <= 0.1);
    near += fresh.back();
    out.push_back(chain[last]);
  }
  const double n = static_cast<double>(log.scans.size());
  if (anchored < 0.9 * n)
    return fail(std::to_string(anchored) + " of " + std::to_string(log.scans.size()) +
                " scans are followed by an anchoring ODOM line (stamp 0)");
  if (near < 0.9 * n)
    return fail(std::to_string(near) + " of " + std::to_string(log.scans.size()) +
                " scans have an ODOM line within 0.1 s before them");
  if (measured) {
    measured->assign(out.size(), true);
    // Scan k's pose from the odometry at its stamp, the previous one's too or the chain restarted
    // at the previous scan (its anchor): then the step between them is the wheels'.
    for (size_t k = 1; k < out.size(); ++k)
      (*measured)[k] = fresh[k] && (fresh[k - 1] || anchors[k - 1]);
  }
  return out;
}

CarmenLog parseCarmenLog(const std::string& text, const std::string& name) {
  CarmenLog log;
  std::vector<size_t> flaser;
  std::istringstream in(text);
  std::string line;
  for (size_t no = 1; std::getline(in, line); ++no) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const Fields f(line, name + ":" + std::to_string(no));
    if (f.size() == 0) continue;
    const std::string& type = f.word(0);
    if (type == "FLASER") {
      parseFlaser(f, log, flaser);
    } else if (type == "ROBOTLASER1") {
      parseRobotLaser(f, log);
    } else if (type == "ODOM") {
      if (f.size() < 8)
        throw ConfigError(f.where(), "ODOM",
                          "expected 'x y theta tv rv accel timestamp', got " +
                              std::to_string(f.size()) + " fields");
      log.odometry.push_back({f.number(7), pose(f, 1)});
    } else if (type == "PARAM") {
      if (f.size() < 3) throw ConfigError(f.where(), "PARAM", "expected 'PARAM name value'");
      const std::string& key = f.word(1);
      if (key == "robot_frontlaser_offset") log.frontlaser_offset = f.number(2);
      if (key == "laser_front_laser_fov") log.fov = deg2rad(f.number(2));
      if (key == "laser_front_laser_resolution" || key == "laser_frontlaser_resolution")
        log.resolution = deg2rad(f.number(2));
    } else {
      ++log.skipped_lines;
    }
  }
  for (size_t i : flaser) {
    CarmenScan& s = log.scans[i];
    const size_t n = s.ranges.size();
    const double fov = log.fov > 0 ? log.fov
                       : log.resolution > 0
                           ? log.resolution * static_cast<double>(n % 2 ? n - 1 : n)
                           : kPi;
    s.angle_increment = n > 1 ? fov / static_cast<double>(n % 2 ? n - 1 : n) : 0.0;
    s.angle_min = -0.5 * fov;
  }
  return log;
}

CarmenLog readCarmenLog(const std::string& path) {
  gzFile gz = gzopen(path.c_str(), "rb");  // reads plain files as they are, too
  if (!gz) throw ConfigError(path, "file", "cannot open");
  std::string text;
  char buf[1 << 16];
  int got;
  while ((got = gzread(gz, buf, sizeof(buf))) > 0) text.append(buf, static_cast<size_t>(got));
  const bool bad = got < 0;
  gzclose(gz);
  if (bad) throw ConfigError(path, "file", "read error (a truncated gzip file?)");
  return parseCarmenLog(text, path);
}

}  // namespace ispace_mapshare
