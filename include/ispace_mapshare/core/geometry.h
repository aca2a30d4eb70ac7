/** \file
 * \brief Minimal SE(2) algebra used by the ROS-free core (metres, radians).
 */
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

namespace ispace_mapshare {

constexpr double kPi = 3.14159265358979323846;
inline double deg2rad(double d) { return d * kPi / 180.0; }
inline double rad2deg(double r) { return r * 180.0 / kPi; }

/** \brief Wraps an angle to (-pi, pi]. */
inline double wrapAngle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

struct Point2 {
  double x = 0.0;
  double y = 0.0;
};

/** \brief The cell of \a v along a grid axis of \a n cells of size \a res from \a origin:
 * floor((v - origin) / res), or -1 outside [0, n) (and for NaN). Exactly the floor's cell, without
 * it (a truncation of a number known to be >= 0): the per-point lookups of the matches. */
inline int axisCell(double v, double origin, double res, int n) {
  const double u = (v - origin) / res;
  return u >= 0.0 && u < n ? static_cast<int>(u) : -1;
}

inline double dist2(const Point2& a, const Point2& b) {
  const double dx = a.x - b.x, dy = a.y - b.y;
  return dx * dx + dy * dy;
}

/** \brief A pose in the plane: position and heading (yaw, radians). */
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double yaw = 0.0;

  /** \brief this (+) b: b expressed in this frame, returned in the parent frame. */
  Pose2 compose(const Pose2& b) const {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return {x + c * b.x - s * b.y, y + s * b.x + c * b.y, wrapAngle(yaw + b.yaw)};
  }
  Pose2 inverse() const {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return {-c * x - s * y, s * x - c * y, wrapAngle(-yaw)};
  }
  /** \brief Maps a point from this frame to the parent frame. */
  Point2 transform(const Point2& p) const {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return {x + c * p.x - s * p.y, y + s * p.x + c * p.y};
  }
  bool isFinite() const { return std::isfinite(x) && std::isfinite(y) && std::isfinite(yaw); }
};

/** \brief A pose's cosine and sine taken once, for many points: transform() and rotate() are
 * Pose2::transform's and a rotation by its yaw, the same arithmetic and so the same values. */
struct Transform2 {
  explicit Transform2(const Pose2& T) : x(T.x), y(T.y), c(std::cos(T.yaw)), s(std::sin(T.yaw)) {}
  Point2 transform(const Point2& p) const { return {x + c * p.x - s * p.y, y + s * p.x + c * p.y}; }
  Point2 rotate(const Point2& v) const { return {c * v.x - s * v.y, s * v.x + c * v.y}; }
  double x, y, c, s;
};

/** \brief Maps every point of \a in by \a T into \a out (resized). */
inline void transformPoints(const Pose2& T, const std::vector<Point2>& in,
                            std::vector<Point2>& out) {
  const Transform2 f(T);
  out.resize(in.size());
  for (size_t i = 0; i < in.size(); ++i) out[i] = f.transform(in[i]);
}

/** \brief Weighted mean of poses (circular mean for yaw) and, if \a cov is given, their
 * weighted covariance over (x, y, yaw). Weights need not be normalised; their sum must be > 0. */
inline Pose2 weightedPoseMean(const std::vector<Pose2>& poses, const std::vector<double>& w,
                              Eigen::Matrix3d* cov = nullptr) {
  double sx = 0, sy = 0, sc = 0, ss = 0, sw = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    sx += w[i] * poses[i].x;
    sy += w[i] * poses[i].y;
    sc += w[i] * std::cos(poses[i].yaw);
    ss += w[i] * std::sin(poses[i].yaw);
    sw += w[i];
  }
  const Pose2 m{sx / sw, sy / sw, std::atan2(ss, sc)};
  if (cov) {
    cov->setZero();
    for (size_t i = 0; i < poses.size(); ++i) {
      const Eigen::Vector3d d(poses[i].x - m.x, poses[i].y - m.y, wrapAngle(poses[i].yaw - m.yaw));
      *cov += (w[i] / sw) * d * d.transpose();
    }
  }
  return m;
}

/** \brief Position and heading error between two poses. */
struct PoseError {
  double xy = 0.0;   ///< metres
  double yaw = 0.0;  ///< radians, absolute
};
inline PoseError poseError(const Pose2& est, const Pose2& truth) {
  return {std::hypot(est.x - truth.x, est.y - truth.y), std::fabs(wrapAngle(est.yaw - truth.yaw))};
}

/** \brief The least-squares rigid transform mapping \a a[k] onto \a b[k] (2-D Kabsch / Umeyama
 * without scale: the rotation from the centred cross-covariance). Sizes must match; empty gives
 * the identity. */
inline Pose2 rigidFit(const std::vector<Point2>& a, const std::vector<Point2>& b) {
  Point2 ma{0, 0}, mb{0, 0};
  for (size_t k = 0; k < a.size(); ++k)
    ma.x += a[k].x, ma.y += a[k].y, mb.x += b[k].x, mb.y += b[k].y;
  const double n = static_cast<double>(a.empty() ? 1 : a.size());
  ma.x /= n, ma.y /= n, mb.x /= n, mb.y /= n;
  double sxx = 0, sxy = 0;  // sums of the centred pairs' dot and cross products
  for (size_t k = 0; k < a.size(); ++k) {
    const double ax = a[k].x - ma.x, ay = a[k].y - ma.y, bx = b[k].x - mb.x, by = b[k].y - mb.y;
    sxx += ax * bx + ay * by;
    sxy += ax * by - ay * bx;
  }
  const double yaw = std::atan2(sxy, sxx);
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {mb.x - (c * ma.x - s * ma.y), mb.y - (s * ma.x + c * ma.y), yaw};
}

}  // namespace ispace_mapshare
