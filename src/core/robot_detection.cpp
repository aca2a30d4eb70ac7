#include "ispace_mapshare/core/robot_detection.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <stdexcept>

namespace ispace_mapshare {

RobotFootprint::RobotFootprint(std::vector<Point2> polygon) : poly_(std::move(polygon)) {
  if (poly_.size() < 3) throw std::invalid_argument("footprint: needs at least 3 vertices");
  double area = 0.0;
  for (size_t k = 0; k < poly_.size(); ++k) {
    const Point2& a = poly_[k];
    const Point2& b = poly_[(k + 1) % poly_.size()];
    if (!std::isfinite(a.x) || !std::isfinite(a.y))
      throw std::invalid_argument("footprint: vertex " + std::to_string(k) + " is not finite");
    if (dist2(a, b) < 1e-12)
      throw std::invalid_argument("footprint: vertices " + std::to_string(k) + " and " +
                                  std::to_string((k + 1) % poly_.size()) + " are equal");
    area += a.x * b.y - b.x * a.y;
  }
  if (std::abs(area) < 1e-6) throw std::invalid_argument("footprint: the polygon has no area");
  const double orient = area > 0 ? 1.0 : -1.0;  // counter-clockwise: outward = edge turned right
  for (size_t k = 0; k < poly_.size(); ++k) {
    const Point2& a = poly_[k];
    const Point2& b = poly_[(k + 1) % poly_.size()];
    const double ex = b.x - a.x, ey = b.y - a.y, len2 = ex * ex + ey * ey;
    const double len = std::sqrt(len2);
    edges_.push_back({a, b, ex, ey, len2, {orient * ey / len, -orient * ex / len}});
    radius_ = std::max(radius_, std::hypot(a.x, a.y));
    for (const Point2& c : poly_) diameter_ = std::max(diameter_, std::sqrt(dist2(a, c)));
  }
}

RobotFootprint RobotFootprint::rectangle(double length, double width, double center_x) {
  const double hl = 0.5 * length, hw = 0.5 * width;
  return RobotFootprint(std::vector<Point2>{{center_x - hl, -hw},
                                            {center_x + hl, -hw},
                                            {center_x + hl, hw},
                                            {center_x - hl, hw}});
}

RobotFootprint parseFootprintString(const std::string& text) {
  // Grammar: '[' point (',' point)* ']' with point = '[' number ',' number ']', spaces anywhere.
  size_t i = 0;
  const auto skip = [&] {
    while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  };
  const auto expect = [&](char c) {
    skip();
    if (i >= text.size() || text[i] != c)
      throw std::invalid_argument("footprint '" + text + "': expected '" + std::string(1, c) +
                                  "' at character " + std::to_string(i + 1) +
                                  " (format [[x, y], [x, y], ...])");
    ++i;
  };
  const auto number = [&] {
    skip();
    const char* start = text.c_str() + i;
    char* end = nullptr;
    const double v = std::strtod(start, &end);
    if (end == start)
      throw std::invalid_argument("footprint '" + text + "': expected a number at character " +
                                  std::to_string(i + 1));
    i += static_cast<size_t>(end - start);
    return v;
  };
  std::vector<Point2> pts;
  expect('[');
  do {
    expect('[');
    const double x = number();
    expect(',');
    const double y = number();
    expect(']');
    pts.push_back({x, y});
    skip();
  } while (i < text.size() && text[i] == ',' && ++i);
  expect(']');
  skip();
  if (i != text.size())
    throw std::invalid_argument("footprint '" + text + "': unexpected text after the last ']'");
  return RobotFootprint(pts);
}

std::vector<RobotCandidate> extractRobotCandidates(const LaserScan2D& scan, const LocalMap& map,
                                                   const RobotDetectionParams& p) {
  std::vector<RobotCandidate> out;
  if (validateScan(scan) != ScanError::kOk) return out;
  const double max_extent = p.footprint.diameter() + p.extent_slack;
  const double clear2 = p.static_clearance * p.static_clearance;
  RobotCandidate cur;
  double cur_range = 0.0;
  bool too_long = false;  // the run already reaches farther than the footprint from its start
  auto flush = [&] {
    if (!too_long && static_cast<int>(cur.points.size()) >= p.min_points) {
      double ext = 0.0;
      for (const Point2& a : cur.points)
        for (const Point2& b : cur.points) ext = std::max(ext, dist2(a, b));
      ext = std::sqrt(ext);
      if (ext >= p.min_extent && ext <= max_extent) {
        Point2 c{0, 0};
        for (const Point2& q : cur.points) c.x += q.x, c.y += q.y;
        c.x /= static_cast<double>(cur.points.size());
        c.y /= static_cast<double>(cur.points.size());
        cur.centroid = c;
        cur.stamp = scan.stamp;
        out.push_back(std::move(cur));
      }
    }
    cur = RobotCandidate{};
    too_long = false;
  };
  const double inc = std::abs(scan.angle_increment);
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    const double r = scan.ranges[b];
    if (!std::isfinite(r) || r < scan.range_min || r > scan.range_max) {
      flush();  // an invalid beam or no return ends a candidate
      continue;
    }
    const double a = scan.angle_min + static_cast<double>(b) * scan.angle_increment;
    const Point2 q{r * std::cos(a), r * std::sin(a)};
    const StaticCell* c = map.nearestStatic(q);
    if (c && dist2(c->centroid, q) <= clear2) {
      flush();
      continue;
    }
    if (!cur.points.empty()) {
      const double gap = std::max(p.cluster_gap, 3.0 * inc * std::max(r, cur_range));
      if (dist2(cur.points.back(), q) > gap * gap) flush();
    }
    cur.points.push_back(q);
    cur_range = r;
    too_long = too_long || dist2(cur.points.front(), q) > max_extent * max_extent;
  }
  flush();
  return out;
}

void RobotCandidateStore::add(double stamp, std::vector<RobotCandidate>&& c) {
  if (seen_++ % stride_ != 0) return;
  stamps_.push_back(stamp);
  for (auto& x : c) kept_.push_back(std::move(x));
  if ((kept_.size() < capacity_ || capacity_ == 0) && (stamps_.size() < max_scans_ || max_scans_ == 0))
    return;
  // Full: keep every second scan kept so far (with its candidates), then every 2 * stride-th.
  std::vector<double> stamps;
  std::vector<RobotCandidate> half;
  everyKthScan(stamps_, kept_, 2, stamps, half);
  kept_.swap(half);
  stamps_.swap(stamps);
  stride_ *= 2;
}

void everyKthScan(const std::vector<double>& stamps, const std::vector<RobotCandidate>& candidates,
                  size_t k, std::vector<double>& kept_stamps, std::vector<RobotCandidate>& kept) {
  k = std::max<size_t>(1, k);
  kept_stamps.clear();
  for (size_t j = 0; j < stamps.size(); j += k) kept_stamps.push_back(stamps[j]);
  kept.clear();
  for (const RobotCandidate& c : candidates)
    if (k == 1 || std::binary_search(kept_stamps.begin(), kept_stamps.end(), c.stamp))
      kept.push_back(c);
}

namespace {
/** The segment of \a traj around \a t: \a i, the index of its first sample. False before the
 * first or after the last stamp, or across a gap longer than \a max_gap. */
bool segmentAt(const std::vector<std::pair<double, Pose2>>& traj, double t, double max_gap,
               size_t& i) {
  if (traj.size() < 2 || !std::isfinite(t)) return false;
  const auto it = std::lower_bound(traj.begin(), traj.end(), t,
                                   [](const std::pair<double, Pose2>& a, double v) {
                                     return a.first < v;
                                   });
  if (it == traj.end()) return false;
  if (it == traj.begin() && it->first > t) return false;
  i = it == traj.begin() ? 0 : static_cast<size_t>(it - traj.begin()) - 1;
  const double span = traj[i + 1].first - traj[i].first;
  return span > 0.0 && !(span > max_gap);
}

/** Pose \a a (its rotation \a fa) composed with the fraction \a f of \a rel: Pose2::compose's
 * arithmetic, so the same value. */
Pose2 along(const Pose2& a, const Transform2& fa, const Pose2& rel, double f) {
  const Point2 q = fa.transform({f * rel.x, f * rel.y});
  return {q.x, q.y, wrapAngle(a.yaw + f * rel.yaw)};
}

Pose2 perSecond(const Pose2& rel, double span) {
  return {rel.x / span, rel.y / span, rel.yaw / span};
}

/** The velocity over +-0.25 s where the path has it (\a poseAt(t, pose)): a refined path moves
 * rigidly with each keyframe and steps a little at the next one, and a step between two samples
 * 0.05 s apart is a wrong velocity (measured: a room sensor's fit cut to 57 % coverage,
 * refused). Where the path does not reach t -+ 0.25 s, \a velocity is left as it came. */
template <class PoseAt>
void smoothVelocity(const PoseAt& poseAt, double t, Pose2& velocity) {
  constexpr double kHalf = 0.25;
  Pose2 a, b;
  if (poseAt(t - kHalf, a) && poseAt(t + kHalf, b))
    velocity = perSecond(a.inverse().compose(b), 2 * kHalf);
}

/** The pose at \a t between the two samples around it, and their relative motion per second. */
bool interpolate(const std::vector<std::pair<double, Pose2>>& traj, double t, Pose2& pose,
                 Pose2& velocity, double max_gap) {
  size_t i = 0;
  if (!segmentAt(traj, t, max_gap, i)) return false;
  const auto& a = traj[i];
  const auto& b = traj[i + 1];
  const double span = b.first - a.first;
  const Pose2 rel = a.second.inverse().compose(b.second);
  pose = along(a.second, Transform2(a.second), rel, (t - a.first) / span);
  velocity = perSecond(rel, span);
  return true;
}
}  // namespace

bool trajectoryMotionAt(const std::vector<std::pair<double, Pose2>>& traj, double t, Pose2& pose,
                        Pose2& velocity, double max_gap) {
  if (!interpolate(traj, t, pose, velocity, max_gap)) return false;
  smoothVelocity(
      [&](double u, Pose2& q) {
        Pose2 unused;
        return interpolate(traj, u, q, unused, max_gap);
      },
      t, velocity);
  return true;
}

TrajectoryMotion::TrajectoryMotion(const std::vector<std::pair<double, Pose2>>& traj,
                                   double max_gap)
    : traj_(traj), max_gap_(max_gap) {
  frames_.reserve(traj.size());
  for (const auto& s : traj) frames_.emplace_back(s.second);
  for (size_t k = 0; k + 1 < traj.size(); ++k)
    rel_.push_back(traj[k].second.inverse().compose(traj[k + 1].second));
}

bool TrajectoryMotion::interpolate(double t, Pose2& pose, Pose2* velocity) const {
  size_t i = 0;
  if (!segmentAt(traj_, t, max_gap_, i)) return false;
  const double span = traj_[i + 1].first - traj_[i].first;
  pose = along(traj_[i].second, frames_[i], rel_[i], (t - traj_[i].first) / span);
  if (velocity) *velocity = perSecond(rel_[i], span);
  return true;
}

bool TrajectoryMotion::operator()(double t, Pose2& pose, Pose2* velocity) const {
  if (!interpolate(t, pose, velocity)) return false;
  if (velocity)
    smoothVelocity([this](double u, Pose2& q) { return interpolate(u, q, nullptr); }, t,
                   *velocity);
  return true;
}

FootprintFrame::FootprintFrame(const Pose2& robot, const Pose2& velocity, const Pose2& sensor,
                               double dt, const RobotFootprint& fp)
    : fp_(fp), sx_(sensor.x), sy_(sensor.y), sc_(std::cos(sensor.yaw)), ss_(std::sin(sensor.yaw)) {
  // As FootprintResidual::operator() at doubles: the robot moved along its own velocity.
  const double c = std::cos(robot.yaw), sn = std::sin(robot.yaw);
  wx_ = c * velocity.x - sn * velocity.y;
  wy_ = sn * velocity.x + c * velocity.y;
  wyaw_ = velocity.yaw;
  rx_ = robot.x + wx_ * dt;
  ry_ = robot.y + wy_ * dt;
  const double ryaw = robot.yaw + wyaw_ * dt;
  rc_ = std::cos(ryaw), rs_ = std::sin(ryaw);
  const double ox = sx_ - rx_, oy = sy_ - ry_;
  viewer_ = {rc_ * ox + rs_ * oy, -rs_ * ox + rc_ * oy};
}

Point2 FootprintFrame::inRobot(const Point2& p, double (*jacobian)[4]) const {
  const double px = sc_ * p.x - ss_ * p.y, py = ss_ * p.x + sc_ * p.y;  // p turned by the yaw
  const double dx = px + sx_ - rx_, dy = py + sy_ - ry_;
  const Point2 uv{rc_ * dx + rs_ * dy, -rs_ * dx + rc_ * dy};
  if (jacobian) {
    // d(qx, qy) / d(s_x, s_y, s_yaw), q = R(s_yaw) p + s; (u, v) = R(ryaw)^T (q - r(dt)).
    const double dq[3][2] = {{1.0, 0.0}, {0.0, 1.0}, {-py, px}};
    for (int i = 0; i < 3; ++i) {
      jacobian[0][i] = rc_ * dq[i][0] + rs_ * dq[i][1];
      jacobian[1][i] = -rs_ * dq[i][0] + rc_ * dq[i][1];
    }
    jacobian[0][3] = -(rc_ * wx_ + rs_ * wy_) + uv.y * wyaw_;
    jacobian[1][3] = (rs_ * wx_ - rc_ * wy_) - uv.x * wyaw_;
  }
  return uv;
}

namespace {
/** A number and its derivatives by (u, v), for RobotFootprint::edgeDistance's gradient: the
 * arithmetic of ceres::Jet<double, 2> for the operations it uses (core does not use Ceres). */
struct UvDual {
  double a;
  double v[2];
};
UvDual operator-(const UvDual& f) { return {-f.a, {-f.v[0], -f.v[1]}}; }
UvDual operator-(const UvDual& f, double s) { return {f.a - s, {f.v[0], f.v[1]}}; }
UvDual operator+(const UvDual& f, const UvDual& g) {
  return {f.a + g.a, {f.v[0] + g.v[0], f.v[1] + g.v[1]}};
}
UvDual operator*(double s, const UvDual& f) { return {f.a * s, {f.v[0] * s, f.v[1] * s}}; }
UvDual operator*(const UvDual& f, const UvDual& g) {
  return {f.a * g.a, {f.a * g.v[0] + f.v[0] * g.a, f.a * g.v[1] + f.v[1] * g.a}};
}
UvDual sqrt(const UvDual& f) {
  const double t = std::sqrt(f.a), inv = 1.0 / (2.0 * t);
  return {t, {f.v[0] * inv, f.v[1] * inv}};
}
}  // namespace

double FootprintFrame::distance(const Point2& p, double grad[4], double scale) const {
  double duv[2][4];
  const Point2 uv = inRobot(p, duv);
  const UvDual e = fp_.edgeDistance(UvDual{uv.x, {1.0, 0.0}}, UvDual{uv.y, {0.0, 1.0}}, &viewer_);
  const double eu = scale * e.v[0], ev = scale * e.v[1];
  for (int i = 0; i < 4; ++i) grad[i] = eu * duv[0][i] + ev * duv[1][i];
  return e.a;
}

double FootprintFrame::distance(const Point2& p) const {
  const Point2 uv = inRobot(p);
  return fp_.edgeDistance(uv.x, uv.y, &viewer_);
}

double footprintDistance(const Point2& p, const Pose2& robot, const Pose2& velocity,
                         const Pose2& sensor, double dt, const RobotFootprint& fp) {
  return FootprintFrame(robot, velocity, sensor, dt, fp).distance(p);
}

double footprintMedianDistance(const std::vector<Point2>& points, const Pose2& robot,
                               const Pose2& velocity, const Pose2& sensor, double dt,
                               const RobotFootprint& fp) {
  if (points.empty()) return 1e9;
  const FootprintFrame f(robot, velocity, sensor, dt, fp);
  std::vector<double> d;
  d.reserve(points.size());
  for (const Point2& p : points) d.push_back(std::abs(f.distance(p)));
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

bool inLineOfSight(const LocalMap& map, const Point2& q, double body_radius) {
  const double r = std::hypot(q.x, q.y);
  const double step = 0.5 * map.resolution();
  for (double d = step; d < r - body_radius; d += step) {
    const int c = map.cellIndex({q.x * d / r, q.y * d / r});
    if (c >= 0 && map.isStatic(c)) return false;
  }
  return true;
}

}  // namespace ispace_mapshare
