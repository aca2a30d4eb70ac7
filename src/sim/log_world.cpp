#include "ispace_mapshare/sim/log_world.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>

namespace ispace_mapshare {

namespace {

/** Grid geometry shared by the counts and their readers. */
struct CellIndex {
  double res, x0, y0;
  int w, h;
  bool cell(double x, double y, int& i, int& j) const {
    i = static_cast<int>(std::floor((x - x0) / res));
    j = static_cast<int>(std::floor((y - y0) / res));
    return i >= 0 && j >= 0 && i < w && j < h;
  }
  size_t at(int i, int j) const { return static_cast<size_t>(j) * w + i; }
};

/** Cell (i, j) of \a g holds \a value (false outside the grid). */
bool holds(const GridMap& g, int i, int j, float value) {
  return i >= 0 && j >= 0 && i < g.width && j < g.height && g.at(i, j) == value;
}

}  // namespace  // namespace

GridMap occupancyFromScans(const std::vector<Pose2>& poses, const std::vector<LaserScan2D>& scans,
                           const LogOccupancyParams& p, std::vector<int>* hits_out) {
  if (poses.size() != scans.size())
    throw std::invalid_argument("occupancyFromScans: " + std::to_string(poses.size()) +
                                " poses for " + std::to_string(scans.size()) + " scans");
  if (!(p.resolution > 0.0) || !(p.max_range > 0.0))
    throw std::invalid_argument("occupancyFromScans: resolution and max_range must be > 0");
  const auto returns = [&](size_t k, const std::function<void(const Point2&)>& f) {
    const LaserScan2D& s = scans[k];
    for (size_t b = 0; b < s.ranges.size(); ++b) {
      const double r = s.ranges[b];
      if (!std::isfinite(r) || r < s.range_min || r > p.max_range) continue;
      const double a = poses[k].yaw + s.angle_min + static_cast<double>(b) * s.angle_increment;
      f({poses[k].x + r * std::cos(a), poses[k].y + r * std::sin(a)});
    }
  };
  double xmin = 1e300, ymin = 1e300, xmax = -1e300, ymax = -1e300;
  const auto grow = [&](const Point2& q) {
    xmin = std::min(xmin, q.x), ymin = std::min(ymin, q.y);
    xmax = std::max(xmax, q.x), ymax = std::max(ymax, q.y);
  };
  size_t in_range = 0;
  for (size_t k = 0; k < scans.size(); ++k) {
    grow({poses[k].x, poses[k].y});
    returns(k, [&](const Point2& q) { grow(q), ++in_range; });
  }
  if (in_range == 0 || !(xmax > xmin) || !(ymax > ymin))
    throw std::invalid_argument("occupancyFromScans: no return in range to build a map from");
  const double margin = 2 * p.resolution;
  CellIndex ix{p.resolution, xmin - margin, ymin - margin,
               static_cast<int>(std::ceil((xmax - xmin + 2 * margin) / p.resolution)) + 1,
               static_cast<int>(std::ceil((ymax - ymin + 2 * margin) / p.resolution)) + 1};
  std::vector<int> hits(static_cast<size_t>(ix.w) * ix.h, 0), passes(hits.size(), 0);
  for (size_t k = 0; k < scans.size(); ++k) {
    const Point2 o{poses[k].x, poses[k].y};
    returns(k, [&](const Point2& q) {
      int i1, j1, i, j;
      if (!ix.cell(q.x, q.y, i1, j1) || !ix.cell(o.x, o.y, i, j)) return;
      // Cells the beam passes through before its return (Bresenham), then the hit.
      const int di = std::abs(i1 - i), dj = std::abs(j1 - j), si = i < i1 ? 1 : -1,
                sj = j < j1 ? 1 : -1;
      int err = di - dj;
      while (i != i1 || j != j1) {
        ++passes[ix.at(i, j)];
        const int e2 = 2 * err;
        if (e2 > -dj) err -= dj, i += si;
        if (e2 < di) err += di, j += sj;
      }
      ++hits[ix.at(i1, j1)];
    });
  }
  GridMap g;
  g.resolution = ix.res;
  g.origin_x = ix.x0;
  g.origin_y = ix.y0;
  g.width = ix.w;
  g.height = ix.h;
  g.occupancy.assign(hits.size(), -1.0f);
  for (size_t k = 0; k < hits.size(); ++k)
    if (hits[k] + passes[k] > 0)
      g.occupancy[k] = static_cast<float>(hits[k]) / static_cast<float>(hits[k] + passes[k]);
  if (hits_out) *hits_out = std::move(hits);
  return g;
}

GridMap structureMap(const GridMap& g, const std::vector<int>& hits, const LogOccupancyParams& p) {
  if (hits.size() != g.occupancy.size())
    throw std::invalid_argument("structureMap: hit counts do not match the grid");
  GridMap m = g;
  for (size_t k = 0; k < hits.size(); ++k) {
    const float r = g.occupancy[k];
    m.occupancy[k] = hits[k] >= p.min_hits && r >= p.occupied_ratio ? 1.0f
                     : r >= 0.0f && r < 0.1f                         ? 0.0f
                                                                     : -1.0f;
  }
  return m;
}

void addStructureCells(World2D& world, const GridMap& structure) {
  addOccupiedCells(world, structure.width, structure.height, structure.resolution,
                   {structure.origin_x, structure.origin_y},
                   [&](int i, int j) { return structure.at(i, j) == 1.0f; });
}

double viewConditioning(const LaserScan2D& scan, const Pose2& pose) {
  std::vector<Point2> pts;
  for (size_t b = 0; b < scan.ranges.size(); ++b) {
    const double r = scan.ranges[b];
    if (!std::isfinite(r)) continue;
    const double a = pose.yaw + scan.angle_min + static_cast<double>(b) * scan.angle_increment;
    pts.push_back({pose.x + r * std::cos(a), pose.y + r * std::sin(a)});
  }
  // Each return's normal from its neighbours within 0.3 m (the line through them), summed.
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  for (size_t k = 0; k < pts.size(); ++k) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    std::vector<Eigen::Vector2d> nb;
    for (size_t m = k >= 3 ? k - 3 : 0; m < std::min(pts.size(), k + 4); ++m)
      if (std::sqrt(dist2(pts[m], pts[k])) < 0.3) nb.emplace_back(pts[m].x, pts[m].y);
    if (nb.size() < 4) continue;
    for (const auto& q : nb) mean += q;
    mean /= static_cast<double>(nb.size());
    Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
    for (const auto& q : nb) c += (q - mean) * (q - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(c);
    const Eigen::Vector2d n = es.eigenvectors().col(0);  // across the local line
    info += n * n.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(info);
  const double hi = es.eigenvalues()(1);
  return hi > 0.0 ? es.eigenvalues()(0) / hi : 0.0;
}

std::vector<WallMount> mountSensorsOnWalls(const World2D& world, const GridMap& g,
                                           const std::vector<Pose2>& robot_path,
                                           const LaserSpec& laser, const WallMountParams& p,
                                           uint64_t seed) {
  const auto structure = [&](int i, int j) { return holds(g, i, j, 1.0f); };
  const auto known_free = [&](int i, int j) { return holds(g, i, j, 0.0f); };
  // Wall cells: structure with known free space beside them.
  std::vector<std::pair<int, int>> walls;
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i)
      if (structure(i, j) && (known_free(i + 1, j) || known_free(i - 1, j) ||
                              known_free(i, j + 1) || known_free(i, j - 1)))
        walls.emplace_back(i, j);
  std::mt19937_64 rng(seed * 2654435761ULL + 11);
  std::shuffle(walls.begin(), walls.end(), rng);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double res = g.resolution, reach = std::min(p.monitoring_range, laser.range_max - 0.3);
  const int win = std::max(2, static_cast<int>(std::lround(0.3 / res)));
  const int clear = static_cast<int>(std::ceil(0.1 / res));
  std::vector<WallMount> out;
  for (const auto& [wi, wj] : walls) {
    if (static_cast<int>(out.size()) >= p.sensors) break;
    // The wall's normal: from the structure around the cell towards the free space around it.
    double nx = 0, ny = 0;
    for (int dj = -win; dj <= win; ++dj)
      for (int di = -win; di <= win; ++di) {
        const double s = known_free(wi + di, wj + dj) ? 1.0 : structure(wi + di, wj + dj) ? -1.0 : 0.0;
        const double l = std::hypot(di, dj);
        if (l > 0) nx += s * di / l, ny += s * dj / l;
      }
    const double nl = std::hypot(nx, ny);
    if (nl < 1.0) continue;  // a corner or a thin pillar: no clear wall to mount on
    nx /= nl, ny /= nl;
    const double off = 0.5 * res + p.wall_offset;
    const Pose2 pose{g.origin_x + (wi + 0.5) * res + nx * off, g.origin_y + (wj + 0.5) * res + ny * off,
                     wrapAngle(std::atan2(ny, nx) + deg2rad(p.yaw_jitter_deg) * u(rng))};
    const int mi = static_cast<int>(std::floor((pose.x - g.origin_x) / res)),
              mj = static_cast<int>(std::floor((pose.y - g.origin_y) / res));
    bool ok = known_free(mi, mj);
    for (int dj = -clear; ok && dj <= clear; ++dj)
      for (int di = -clear; ok && di <= clear; ++di) ok = !structure(mi + di, mj + dj);
    if (!ok) continue;
    if (std::any_of(out.begin(), out.end(), [&](const WallMount& m) {
          return std::hypot(m.pose.x - pose.x, m.pose.y - pose.y) < p.min_separation;
        }))
      continue;
    // The robot's path in view: in range, in the field of view, in line of sight.
    double in_view = 0.0;
    for (size_t k = 1; k < robot_path.size(); ++k) {
      const double dx = robot_path[k].x - pose.x, dy = robot_path[k].y - pose.y;
      const double d = std::hypot(dx, dy);
      if (d > reach || d < 0.3) continue;
      const double bearing = wrapAngle(std::atan2(dy, dx) - pose.yaw);
      if (std::fabs(bearing) > 0.5 * laser.fov) continue;
      if (world.raycast({pose.x, pose.y}, std::atan2(dy, dx), d) < d - 0.3) continue;
      in_view += std::hypot(robot_path[k].x - robot_path[k - 1].x,
                            robot_path[k].y - robot_path[k - 1].y);
    }
    if (in_view < p.min_path_in_view) continue;
    const LaserScan2D view = simulateScan(world, pose, laser, nullptr);
    const double returns =
        static_cast<double>(std::count_if(view.ranges.begin(), view.ranges.end(),
                                          [](float r) { return std::isfinite(r); })) /
        static_cast<double>(std::max<size_t>(1, view.ranges.size()));
    if (returns < p.min_returns) continue;
    out.push_back({pose, in_view, returns, viewConditioning(view, pose)});
  }
  return out;
}

Pose2 interpolatePose(const std::vector<TimedPose>& traj, double t) {
  if (traj.empty()) throw std::invalid_argument("interpolatePose: an empty trajectory");
  if (t <= traj.front().first) return traj.front().second;
  if (t >= traj.back().first) return traj.back().second;
  const auto it = std::upper_bound(traj.begin(), traj.end(), t,
                                   [](double v, const TimedPose& p) { return v < p.first; });
  const TimedPose &b = *it, &a = *(it - 1);
  const double f = b.first > a.first ? (t - a.first) / (b.first - a.first) : 0.0;
  return {a.second.x + f * (b.second.x - a.second.x), a.second.y + f * (b.second.y - a.second.y),
          wrapAngle(a.second.yaw + f * wrapAngle(b.second.yaw - a.second.yaw))};
}

size_t simulateFixedSensors(const World2D& world, const std::vector<FixedSensorConfig>& sensors,
                            const std::vector<TimedPose>& truth, const RobotFootprint& footprint,
                            double t0, double t1, uint64_t seed,
                            const std::function<void(int, const LaserScan2D&)>& sink) {
  struct Tick {
    double t;
    int sensor;
  };
  std::vector<Tick> ticks;
  std::vector<std::mt19937_64> rng;
  std::vector<LaserScan2D> exact;  // each sensor's static view, cast once
  for (size_t s = 0; s < sensors.size(); ++s) {
    rng.emplace_back(seed * 1000003ULL + 100 + s);
    const double period = 1.0 / sensors[s].laser.rate;
    const double phase = period * std::uniform_real_distribution<double>(0.0, 1.0)(rng.back());
    for (double t = t0 + phase; t <= t1; t += period) ticks.push_back({t, static_cast<int>(s)});
    exact.push_back(simulateScan(world, sensors[s].actual, sensors[s].laser.spec, nullptr));
  }
  std::stable_sort(ticks.begin(), ticks.end(),
                   [](const Tick& a, const Tick& b) { return a.t < b.t; });
  const double body = footprint.radius();
  for (const Tick& k : ticks) {
    const FixedSensorConfig& s = sensors[static_cast<size_t>(k.sensor)];
    const Pose2 robot = interpolatePose(truth, k.t);
    LaserScan2D scan;
    if (std::hypot(robot.x - s.actual.x, robot.y - s.actual.y) <= s.laser.spec.range_max + body) {
      const std::vector<Segment> outline = outlineAt(robot, footprint.polygon());
      scan = simulateScan(world, s.actual, s.laser.spec, &rng[k.sensor], 0.0, nullptr, &outline);
    } else {  // the robot is out of reach: the static view, with fresh noise
      scan = exact[k.sensor];
      applyLaserNoise(scan, s.laser.spec, &rng[k.sensor]);
    }
    scan.stamp = k.t + s.clock_offset;
    sink(k.sensor, scan);
  }
  return ticks.size();
}

}  // namespace ispace_mapshare
