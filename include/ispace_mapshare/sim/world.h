/** \file
 * \brief A 2D world of line segments (walls, furniture) and circles (pillars, people) with exact
 * ray casting, and a laser simulator on top of it. Used by the scenarios, tests and benchmarks.
 */
#pragma once

#include <functional>
#include <random>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/laser_scan.h"

namespace ispace_mapshare {

struct Segment {
  Point2 a, b;
};
struct Circle {
  Point2 c;
  double r = 0.0;
};

/** \brief Exact distance along a ray (origin o, unit direction d) to a segment / circle, or +Inf.
 */
double raySegment(const Point2& o, double dx, double dy, const Segment& s);
double rayCircle(const Point2& o, double dx, double dy, const Circle& c);

/** \brief Static geometry with a uniform bucket grid so ray casting stays fast in large buildings.
 */
class World2D {
 public:
  void addSegment(const Point2& a, const Point2& b);
  /** \brief Consecutive points joined by segments (closed: last joins first). */
  void addPolyline(const std::vector<Point2>& pts, bool closed);
  /** \brief An axis-aligned box centred at (cx, cy), rotated by yaw. */
  void addBox(double cx, double cy, double w, double h, double yaw = 0.0);
  void addCircle(const Point2& c, double r);

  const std::vector<Segment>& segments() const { return segments_; }
  const std::vector<Circle>& circles() const { return circles_; }

  /** \brief Distance from \a o along heading \a angle to the first static surface, capped at
   * \a max_range (returns +Inf when nothing is hit within it). Also tests \a dynamic circles
   * (people) and \a dynamic_segments (the robot's footprint). */
  double raycast(const Point2& o, double angle, double max_range,
                 const std::vector<Circle>* dynamic = nullptr,
                 const std::vector<Segment>* dynamic_segments = nullptr) const;

  /** \brief Bounding box of all geometry. */
  void bounds(double& xmin, double& ymin, double& xmax, double& ymax) const;

 private:
  void ensureIndex() const;
  std::vector<Segment> segments_;
  std::vector<Circle> circles_;
  // Bucket index (built lazily): cells of bucket_ m listing segment and circle ids.
  mutable bool indexed_ = false;
  mutable double bx0_ = 0, by0_ = 0, bsize_ = 1.0;
  mutable int bw_ = 0, bh_ = 0;
  mutable std::vector<std::vector<int>> bucket_;  // ids: >= 0 segment, < 0 circle (-1 - k)
  mutable std::vector<int> stamp_;
  mutable int query_ = 0;
};

/** \brief A laser's geometry and noise. Beams are spread over the field of view centred on x. */
struct LaserSpec {
  double fov = deg2rad(270.0);
  int beams = 1081;
  double range_min = 0.02;
  double range_max = 30.0;
  double noise_sigma = 0.01;  ///< Gaussian range noise (m)
  double dropout = 0.0;       ///< probability a beam returns NaN (invalid)
};

/** \brief Simulates one scan of \a spec at \a sensor_pose (world frame). Beams that hit nothing
 * within range_max return +Inf (REP 117). */
LaserScan2D simulateScan(const World2D& world, const Pose2& sensor_pose, const LaserSpec& spec,
                         std::mt19937_64* rng, double stamp = 0.0,
                         const std::vector<Circle>* dynamic = nullptr,
                         const std::vector<Segment>* dynamic_segments = nullptr);

/** \brief The occupied cells of a \a cols x \a rows grid of \a res m cells (lower-left corner
 * at \a origin; \a occupied(col, row), row 0 at the bottom) as boxes in \a world, a run of
 * cells along a row as one box. */
void addOccupiedCells(World2D& world, int cols, int rows, double res, const Point2& origin,
                      const std::function<bool(int col, int row)>& occupied);

/** \brief The range noise, the limits and the dropout of \a spec applied to the exact ranges of
 * \a scan (what simulateScan() does after casting; nothing random without \a rng). */
void applyLaserNoise(LaserScan2D& scan, const LaserSpec& spec, std::mt19937_64* rng);

/** \brief The closed outline \a polygon (a robot's footprint, in its own frame) at \a pose
 * (world frame), as segments for simulateScan()'s dynamic_segments. */
std::vector<Segment> outlineAt(const Pose2& pose, const std::vector<Point2>& polygon);

}  // namespace ispace_mapshare
