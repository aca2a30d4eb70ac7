#include "ispace_mapshare/sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ispace_mapshare {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

double raySegment(const Point2& o, double dx, double dy, const Segment& s) {
  const double ex = s.b.x - s.a.x, ey = s.b.y - s.a.y;
  const double den = dx * ey - dy * ex;
  if (std::fabs(den) < 1e-15) return kInf;
  const double ax = s.a.x - o.x, ay = s.a.y - o.y;
  const double t = (ax * ey - ay * ex) / den;  // along the ray
  const double u = (ax * dy - ay * dx) / den;  // along the segment
  if (t < 0.0 || u < 0.0 || u > 1.0) return kInf;
  return t;
}

double rayCircle(const Point2& o, double dx, double dy, const Circle& c) {
  const double fx = o.x - c.c.x, fy = o.y - c.c.y;
  const double b = fx * dx + fy * dy;
  const double cc = fx * fx + fy * fy - c.r * c.r;
  const double disc = b * b - cc;
  if (disc < 0.0) return kInf;
  const double sq = std::sqrt(disc);
  const double t0 = -b - sq;
  if (t0 >= 0.0) return t0;
  const double t1 = -b + sq;
  return cc < 0.0 ? kInf : (t1 >= 0.0 ? t1 : kInf);  // origin inside: not visible
}

void World2D::addSegment(const Point2& a, const Point2& b) {
  segments_.push_back({a, b});
  indexed_ = false;
}
void World2D::addPolyline(const std::vector<Point2>& pts, bool closed) {
  for (size_t i = 0; i + 1 < pts.size(); ++i) addSegment(pts[i], pts[i + 1]);
  if (closed && pts.size() > 2) addSegment(pts.back(), pts.front());
}
void World2D::addBox(double cx, double cy, double w, double h, double yaw) {
  const Pose2 T{cx, cy, yaw};
  const double hw = 0.5 * w, hh = 0.5 * h;
  addPolyline({T.transform({-hw, -hh}), T.transform({hw, -hh}), T.transform({hw, hh}),
               T.transform({-hw, hh})},
              true);
}
void World2D::addCircle(const Point2& c, double r) {
  circles_.push_back({c, r});
  indexed_ = false;
}

void World2D::bounds(double& xmin, double& ymin, double& xmax, double& ymax) const {
  xmin = ymin = kInf;
  xmax = ymax = -kInf;
  for (const auto& s : segments_)
    for (const auto& p : {s.a, s.b}) {
      xmin = std::min(xmin, p.x);
      xmax = std::max(xmax, p.x);
      ymin = std::min(ymin, p.y);
      ymax = std::max(ymax, p.y);
    }
  for (const auto& c : circles_) {
    xmin = std::min(xmin, c.c.x - c.r);
    xmax = std::max(xmax, c.c.x + c.r);
    ymin = std::min(ymin, c.c.y - c.r);
    ymax = std::max(ymax, c.c.y + c.r);
  }
  if (xmin > xmax) xmin = ymin = xmax = ymax = 0.0;
}

void World2D::ensureIndex() const {
  if (indexed_) return;
  double x0, y0, x1, y1;
  bounds(x0, y0, x1, y1);
  bsize_ = 1.0;
  bx0_ = x0 - 1.0;
  by0_ = y0 - 1.0;
  bw_ = std::max(1, static_cast<int>(std::ceil((x1 - x0 + 2.0) / bsize_)));
  bh_ = std::max(1, static_cast<int>(std::ceil((y1 - y0 + 2.0) / bsize_)));
  bucket_.assign(static_cast<size_t>(bw_) * bh_, {});
  auto cellRange = [&](double ax, double ay, double bx, double by, int id) {
    const int i0 =
        std::clamp(static_cast<int>(std::floor((std::min(ax, bx) - bx0_) / bsize_)), 0, bw_ - 1);
    const int i1 =
        std::clamp(static_cast<int>(std::floor((std::max(ax, bx) - bx0_) / bsize_)), 0, bw_ - 1);
    const int j0 =
        std::clamp(static_cast<int>(std::floor((std::min(ay, by) - by0_) / bsize_)), 0, bh_ - 1);
    const int j1 =
        std::clamp(static_cast<int>(std::floor((std::max(ay, by) - by0_) / bsize_)), 0, bh_ - 1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) bucket_[j * bw_ + i].push_back(id);
  };
  for (size_t k = 0; k < segments_.size(); ++k)
    cellRange(segments_[k].a.x, segments_[k].a.y, segments_[k].b.x, segments_[k].b.y,
              static_cast<int>(k));
  for (size_t k = 0; k < circles_.size(); ++k) {
    const auto& c = circles_[k];
    cellRange(c.c.x - c.r, c.c.y - c.r, c.c.x + c.r, c.c.y + c.r, -1 - static_cast<int>(k));
  }
  stamp_.assign(segments_.size() + circles_.size(), -1);
  query_ = 0;
  indexed_ = true;
}

double World2D::raycast(const Point2& o, double angle, double max_range,
                        const std::vector<Circle>* dynamic,
                        const std::vector<Segment>* dynamic_segments) const {
  ensureIndex();
  const double dx = std::cos(angle), dy = std::sin(angle);
  double best = kInf;
  if (dynamic)
    for (const auto& c : *dynamic) best = std::min(best, rayCircle(o, dx, dy, c));
  if (dynamic_segments)
    for (const auto& g : *dynamic_segments) best = std::min(best, raySegment(o, dx, dy, g));
  // March the bucket grid along the ray (Amanatides-Woo) and stop at the first bucket that
  // contains a hit closer than the bucket's exit.
  if (++query_ == std::numeric_limits<int>::max()) {
    std::fill(stamp_.begin(), stamp_.end(), -1);
    query_ = 0;
  }
  double px = (o.x - bx0_) / bsize_, py = (o.y - by0_) / bsize_;
  int i = static_cast<int>(std::floor(px)), j = static_cast<int>(std::floor(py));
  const int si = dx > 0 ? 1 : -1, sj = dy > 0 ? 1 : -1;
  const double tdx = std::fabs(dx) > 1e-15 ? bsize_ / std::fabs(dx) : kInf;
  const double tdy = std::fabs(dy) > 1e-15 ? bsize_ / std::fabs(dy) : kInf;
  double tx =
      std::fabs(dx) > 1e-15 ? ((dx > 0 ? (i + 1 - px) : (px - i)) * bsize_) / std::fabs(dx) : kInf;
  double ty =
      std::fabs(dy) > 1e-15 ? ((dy > 0 ? (j + 1 - py) : (py - j)) * bsize_) / std::fabs(dy) : kInf;
  const double limit = std::min(max_range, best);
  double t_enter = 0.0;
  // A ray starting outside the grid: fall back to testing everything.
  const bool inside = i >= 0 && j >= 0 && i < bw_ && j < bh_;
  if (!inside) {
    for (const auto& s : segments_) best = std::min(best, raySegment(o, dx, dy, s));
    for (const auto& c : circles_) best = std::min(best, rayCircle(o, dx, dy, c));
    return best <= max_range ? best : kInf;
  }
  while (i >= 0 && j >= 0 && i < bw_ && j < bh_ && t_enter <= limit && t_enter <= best) {
    for (int id : bucket_[j * bw_ + i]) {
      const size_t slot =
          id >= 0 ? static_cast<size_t>(id) : segments_.size() + static_cast<size_t>(-1 - id);
      if (stamp_[slot] == query_) continue;
      stamp_[slot] = query_;
      const double t =
          id >= 0 ? raySegment(o, dx, dy, segments_[id]) : rayCircle(o, dx, dy, circles_[-1 - id]);
      best = std::min(best, t);
    }
    if (tx < ty) {
      t_enter = tx;
      tx += tdx;
      i += si;
    } else {
      t_enter = ty;
      ty += tdy;
      j += sj;
    }
  }
  return best <= max_range ? best : kInf;
}

namespace {
/** One beam's exact range \a r with the noise, limits and dropout of \a spec. */
float noisyRange(double r, const LaserSpec& spec, std::mt19937_64* rng,
                 std::normal_distribution<double>& noise, std::uniform_real_distribution<double>& u) {
  if (std::isfinite(r) && rng && spec.noise_sigma > 0.0) r += noise(*rng);
  if (std::isfinite(r) && r > spec.range_max) r = kInf;
  if (std::isfinite(r) && r < spec.range_min) r = spec.range_min;
  if (rng && spec.dropout > 0.0 && u(*rng) < spec.dropout)
    r = std::numeric_limits<double>::quiet_NaN();
  return static_cast<float>(r);
}
}  // namespace

LaserScan2D simulateScan(const World2D& world, const Pose2& pose, const LaserSpec& spec,
                         std::mt19937_64* rng, double stamp, const std::vector<Circle>* dynamic,
                         const std::vector<Segment>* dynamic_segments) {
  LaserScan2D s;
  s.stamp = stamp;
  s.angle_min = -0.5 * spec.fov;
  s.angle_max = 0.5 * spec.fov;
  s.angle_increment = spec.beams > 1 ? spec.fov / (spec.beams - 1) : 0.0;
  s.range_min = spec.range_min;
  s.range_max = spec.range_max;
  s.ranges.resize(spec.beams);
  std::normal_distribution<double> noise(0.0, spec.noise_sigma);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int b = 0; b < spec.beams; ++b) {
    const double a = s.angle_min + b * s.angle_increment;
    s.ranges[b] = noisyRange(world.raycast({pose.x, pose.y}, pose.yaw + a, spec.range_max,
                                           dynamic, dynamic_segments),
                             spec, rng, noise, u);
  }
  return s;
}

void applyLaserNoise(LaserScan2D& s, const LaserSpec& spec, std::mt19937_64* rng) {
  std::normal_distribution<double> noise(0.0, spec.noise_sigma);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (float& r : s.ranges) r = noisyRange(r, spec, rng, noise, u);
}

void addOccupiedCells(World2D& world, int cols, int rows, double res, const Point2& origin,
                      const std::function<bool(int col, int row)>& occupied) {
  for (int r = 0; r < rows; ++r) {
    int run = -1;  // the first column of the run of occupied cells, -1 outside one
    for (int c = 0; c <= cols; ++c) {
      const bool occ = c < cols && occupied(c, r);
      if (occ && run < 0) run = c;
      if (!occ && run >= 0) {
        const double x0 = origin.x + run * res, x1 = origin.x + c * res;
        const double y0 = origin.y + r * res;
        world.addBox(0.5 * (x0 + x1), y0 + 0.5 * res, x1 - x0, res);
        run = -1;
      }
    }
  }
}

std::vector<Segment> outlineAt(const Pose2& pose, const std::vector<Point2>& polygon) {
  std::vector<Segment> out;
  for (size_t v = 0; v < polygon.size(); ++v)
    out.push_back({pose.transform(polygon[v]), pose.transform(polygon[(v + 1) % polygon.size()])});
  return out;
}

}  // namespace ispace_mapshare
