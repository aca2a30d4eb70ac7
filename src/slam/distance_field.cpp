#include "ispace_mapshare/slam/distance_field.h"

#include <algorithm>
#include <cmath>

namespace ispace_mapshare {

void DistanceField::initModel(const LikelihoodFieldParams& p) {
  p_ = p;
  random_term_ = p_.z_random / p_.max_range;
  const double dmax = p_.max_distance;
  log_floor_ =
      std::log(random_term_ + p_.z_hit * std::exp(-0.5 * dmax * dmax / (p_.sigma * p_.sigma)));
  // The hit model tabulated over [0, max_distance] (log and exp per point dominated the match).
  lut_.resize(kLutSize + 1);
  for (int k = 0; k <= kLutSize; ++k) {
    const double d = dmax * k / kLutSize;
    lut_[k] = std::log(random_term_ + p_.z_hit * std::exp(-0.5 * d * d / (p_.sigma * p_.sigma)));
  }
}

DistanceField DistanceField::fromElements(double res, const Point2& center, double reach,
                                          const std::vector<SurfaceElement>& elements,
                                          const LikelihoodFieldParams& p) {
  DistanceField f;
  f.initModel(p);
  f.res_ = res;
  const double dmax = p.max_distance;
  // The window: the points' bounding box (plus max_distance), within reach of the centre.
  double x0 = center.x + reach, y0 = center.y + reach, x1 = center.x - reach, y1 = center.y - reach;
  for (const SurfaceElement& e : elements) {
    const Point2& q = e.point;
    x0 = std::min(x0, q.x);
    y0 = std::min(y0, q.y);
    x1 = std::max(x1, q.x);
    y1 = std::max(y1, q.y);
  }
  x0 = std::max(x0 - dmax, center.x - reach);
  y0 = std::max(y0 - dmax, center.y - reach);
  x1 = std::min(x1 + dmax, center.x + reach);
  y1 = std::min(y1 + dmax, center.y + reach);
  f.ox_ = x0;
  f.oy_ = y0;
  f.w_ = std::max(2, static_cast<int>(std::ceil((x1 - x0) / res)));
  f.h_ = std::max(2, static_cast<int>(std::ceil((y1 - y0) / res)));
  const float start = static_cast<float>(dmax * dmax);  // every cell's value before any element
  f.d_.assign(static_cast<size_t>(f.w_) * f.h_, start);
  f.nearest_.assign(f.d_.size(), -1);
  f.elements_ = elements;
  const int k = static_cast<int>(std::ceil(dmax / res));
  // A cell never holds more than its initial value, so a row of centres that far from an
  // element or farther cannot change owner (a row in nine at the defaults; the same comparisons
  // in the same order otherwise). Narrowing each row to the disc's chord cost more than it saved
  // (a division and a square root per row of nine cells).
  std::vector<double> dx2(2 * k + 1);  // squared offsets of the columns from the element
  for (size_t n = 0; n < elements.size(); ++n) {
    const Point2& q = elements[n].point;
    const int ci = static_cast<int>(std::floor((q.x - f.ox_) / res));
    const int cj = static_cast<int>(std::floor((q.y - f.oy_) / res));
    const int a0 = std::max(0, ci - k), a1 = std::min(f.w_ - 1, ci + k);
    for (int a = a0; a <= a1; ++a) {
      const double vx = f.ox_ + (a + 0.5) * res - q.x;
      dx2[a - a0] = vx * vx;
    }
    for (int b = std::max(0, cj - k); b <= std::min(f.h_ - 1, cj + k); ++b) {
      const double vy = f.oy_ + (b + 0.5) * res - q.y, vy2 = vy * vy;
      if (!(vy2 < start)) continue;
      float* d = f.d_.data() + static_cast<size_t>(b) * f.w_;
      int* owner = f.nearest_.data() + static_cast<size_t>(b) * f.w_;
      for (int a = a0; a <= a1; ++a) {
        // The nearest point (Euclidean) owns the cell; queries then measure point-to-line to it.
        const double e2 = dx2[a - a0] + vy2;
        if (e2 < d[a]) {
          d[a] = static_cast<float>(e2);
          owner[a] = static_cast<int>(n);
        }
      }
    }
  }
  return f;
}

double DistanceField::elementDistance(int e, double x, double y) const {
  const SurfaceElement& el = elements_[e];
  const Point2& q = el.point;
  const Point2& nv = el.normal;
  const double vx = x - q.x, vy = y - q.y;
  if (nv.x != 0.0 || nv.y != 0.0) {
    const double along = -nv.y * vx + nv.x * vy;
    if (std::fabs(along) <= el.reach) return std::fabs(nv.x * vx + nv.y * vy);
  }
  return std::sqrt(vx * vx + vy * vy);
}

int DistanceField::elementAt(double x, double y) const {
  const int a = axisCell(x, ox_, res_, w_);
  if (a < 0) return -1;
  const int b = axisCell(y, oy_, res_, h_);
  return b < 0 ? -1 : nearest_[static_cast<size_t>(b) * w_ + a];
}

double DistanceField::distance(double x, double y) const {
  const int e = elementAt(x, y);
  return e < 0 ? p_.max_distance : std::min(p_.max_distance, elementDistance(e, x, y));
}

double DistanceField::logLikelihood(const std::vector<Point2>& pts, const Pose2& pose,
                                    int stride) const {
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  const double scale = kLutSize / p_.max_distance;
  double ll = 0.0;
  for (size_t i = 0; i < pts.size(); i += std::max(1, stride)) {
    const Point2& p = pts[i];
    const double u = distance(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y) * scale;
    if (u >= kLutSize) {
      ll += log_floor_;
      continue;
    }
    const int k = static_cast<int>(u);
    ll += lut_[k] + (u - k) * (lut_[k + 1] - lut_[k]);
  }
  return ll;
}

int DistanceField::gaussNewton(const std::vector<Point2>& pts, const Pose2& pose, int stride,
                               double inlier_distance, double sigma, Eigen::Matrix3d& H,
                               Eigen::Vector3d& g) const {
  H.setZero();
  g.setZero();
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw), w = 1.0 / (sigma * sigma);
  int n = 0;
  for (size_t i = 0; i < pts.size(); i += std::max(1, stride)) {
    const double rx = c * pts[i].x - s * pts[i].y, ry = s * pts[i].x + c * pts[i].y;
    const double x = pose.x + rx, y = pose.y + ry;
    const int e = elementAt(x, y);
    if (e < 0 || elementDistance(e, x, y) > inlier_distance) continue;
    const SurfaceElement& el = elements_[e];
    const double vx = x - el.point.x, vy = y - el.point.y;
    const bool line = (el.normal.x != 0.0 || el.normal.y != 0.0) &&
                      std::fabs(-el.normal.y * vx + el.normal.x * vy) <= el.reach;
    // d q / d (x, y, yaw) = [I | (-ry, rx)].
    if (line) {
      const Eigen::Vector3d J(el.normal.x, el.normal.y, -el.normal.x * ry + el.normal.y * rx);
      const double r = el.normal.x * vx + el.normal.y * vy;
      H += w * J * J.transpose();
      g += w * J * r;
      ++n;
    }
    // A point without a normal (a corner, a sparse return) is left out: point-to-point terms
    // would tell "where along the wall" from where the beams happened to fall.
  }
  return n;
}

double DistanceField::matchedFraction(const std::vector<Point2>& pts, const Pose2& pose,
                                      double radius) const {
  if (pts.empty()) return 0.0;
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  size_t n = 0, used = 0;
  for (size_t i = 0; i < pts.size(); i += 4, ++used) {
    const Point2& p = pts[i];
    n += distance(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y) < radius;
  }
  return static_cast<double>(n) / used;
}

namespace {
std::vector<Point2> scanNormals(const std::vector<Point2>& pts, double radius) {
  std::vector<Point2> out(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    // Wider where the returns are sparse (far, grazing): at least 2.5 gaps to the neighbours.
    double gap = 0.0;
    if (i > 0) gap = std::max(gap, std::sqrt(dist2(pts[i], pts[i - 1])));
    if (i + 1 < pts.size()) gap = std::max(gap, std::sqrt(dist2(pts[i], pts[i + 1])));
    const double r = std::max(radius, std::min(1.0, 2.5 * gap)), r2 = r * r;
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    int n = 0;
    const size_t lo = i >= 15 ? i - 15 : 0, hi = std::min(pts.size() - 1, i + 15);
    for (size_t k = lo; k <= hi; ++k) {
      if (dist2(pts[k], pts[i]) > r2) continue;
      sx += pts[k].x;
      sy += pts[k].y;
      sxx += pts[k].x * pts[k].x;
      syy += pts[k].y * pts[k].y;
      sxy += pts[k].x * pts[k].y;
      ++n;
    }
    if (n < 3) continue;
    const double mx = sx / n, my = sy / n;
    const double a = sxx / n - mx * mx, b = sxy / n - mx * my, d = syy / n - my * my;
    const double tr = 0.5 * (a + d), disc = std::sqrt(std::max(0.0, tr * tr - (a * d - b * b)));
    const double l1 = tr + disc, l0 = tr - disc;
    if (l1 <= 0.0 || l0 > 0.05 * l1) continue;  // not a line
    double dx = std::fabs(b) > 1e-15 ? b : (a >= d ? 1.0 : 0.0);
    double dy = std::fabs(b) > 1e-15 ? l1 - a : (a >= d ? 0.0 : 1.0);
    const double nn = std::hypot(dx, dy);
    out[i] = {-dy / nn, dx / nn};
  }
  return out;
}
}  // namespace

std::vector<SurfaceElement> scanElements(const std::vector<Point2>& pts, int stride,
                                         double min_reach, double max_reach, double radius) {
  const std::vector<Point2> normals = scanNormals(pts, radius);
  std::vector<SurfaceElement> out;
  for (size_t k = 0; k < pts.size(); k += static_cast<size_t>(std::max(1, stride)))
    out.push_back({pts[k], normals[k], min_reach});
  for (size_t k = 0; k < out.size(); ++k) {
    double gap = 0.0;
    if (k > 0) gap = std::max(gap, std::sqrt(dist2(out[k].point, out[k - 1].point)));
    if (k + 1 < out.size()) gap = std::max(gap, std::sqrt(dist2(out[k].point, out[k + 1].point)));
    out[k].reach = std::max(min_reach, std::min(max_reach, 0.6 * gap));
  }
  return out;
}

namespace {
SurfaceElement rotated(const Pose2& T, double c, double s, const SurfaceElement& e) {
  // Pose2::transform's expressions, with its cosine and sine.
  return {{T.x + c * e.point.x - s * e.point.y, T.y + s * e.point.x + c * e.point.y},
          {c * e.normal.x - s * e.normal.y, s * e.normal.x + c * e.normal.y},
          e.reach};
}
}  // namespace

SurfaceElement transformElement(const Pose2& T, const SurfaceElement& e) {
  return rotated(T, std::cos(T.yaw), std::sin(T.yaw), e);
}

void appendTransformed(const Pose2& T, const std::vector<SurfaceElement>& in,
                       std::vector<SurfaceElement>& out) {
  const double c = std::cos(T.yaw), s = std::sin(T.yaw);
  for (const SurfaceElement& e : in) out.push_back(rotated(T, c, s, e));
}

}  // namespace ispace_mapshare
