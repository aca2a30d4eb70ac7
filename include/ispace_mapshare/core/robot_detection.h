/** \file
 * \brief The robot as a calibration target (issue: no initial guess): a fixed sensor's scans
 * contain the robot's body when it passes. This file finds the candidates in one scan: runs of
 * returns that are not the sensor's static structure and are no larger than the robot's
 * footprint. Which candidates are the robot (and not a person) is decided against the robot's
 * own trajectory: by the sensors' filters, per particle, from the distance of a candidate's
 * returns to the footprint's outline (the geometry at the end of this file), and by the fit of
 * refine/robot_target.h.
 */
#pragma once

#include <cmath>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

/** \brief The robot's outline at the fixed sensors' height, in base_link: a polygon in
 * move_base's `footprint` convention (list of [x, y], either orientation, closed implicitly). */
class RobotFootprint {
 public:
  RobotFootprint() : RobotFootprint(pioneer3dx()) {}
  /** \brief Throws std::invalid_argument for fewer than 3 vertices, non-finite ones, a zero
   * area or a self-touching outline (two equal consecutive vertices). */
  explicit RobotFootprint(std::vector<Point2> polygon);
  /** \brief A Pioneer 3-DX body: 0.455 m long, 0.381 m wide, centred on base_link. */
  static RobotFootprint pioneer3dx() { return rectangle(0.455, 0.381); }
  static RobotFootprint rectangle(double length, double width, double center_x = 0.0);

  const std::vector<Point2>& polygon() const { return poly_; }
  /** \brief Largest distance between two vertices (m). */
  double diameter() const { return diameter_; }
  /** \brief Largest distance of a vertex from base_link (m). */
  double radius() const { return radius_; }

  /** \brief Signed distance (m, > 0 outside) from \a (x, y) in base_link to the outline: to the
   * nearest edge's line where the point projects onto that edge, else to its nearest vertex.
   * Templated for Ceres' automatic derivatives: the nearest edge is chosen on the values, the
   * distance is differentiated along it. With \a viewer (base_link), only the edges that face it
   * count (all of them if none does: a viewer inside the outline): a sensor sees the near side of
   * the body only, and its returns fitted to the far side put the sensor one body width off
   * along its view (measured: a room sensor 0.39 m off, its 26 detections at 0.016 m RMS). */
  template <typename T>
  T edgeDistance(const T& x, const T& y, const Point2* viewer = nullptr) const {
    using std::sqrt;
    double best = 1e300, best_u = 0.0;
    size_t e = 0;
    const double px = scalar(x), py = scalar(y);
    for (size_t k = 0; k < edges_.size(); ++k) {
      const Edge& g = edges_[k];
      const Point2& a = g.a;
      if (viewer && g.n.x * (viewer->x - a.x) + g.n.y * (viewer->y - a.y) <= 0.0)
        continue;  // its back to the viewer
      double u = ((px - a.x) * g.ex + (py - a.y) * g.ey) / g.len2;
      u = u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
      const double dx = px - a.x - u * g.ex, dy = py - a.y - u * g.ey;
      const double d = dx * dx + dy * dy;
      if (d < best) best = d, e = k, best_u = u;
    }
    if (viewer && best == 1e300) return edgeDistance(x, y);
    const Edge& g = edges_[e];
    const Point2& a = g.a;
    const T line = g.n.x * (x - a.x) + g.n.y * (y - a.y);
    if (best_u > 0.0 && best_u < 1.0) return line;
    // Beyond the edge's ends: the distance to the vertex, with the side of the edge's line.
    const Point2& v = best_u <= 0.0 ? a : g.b;
    if (best < 1e-24) return line;
    const T dist = sqrt((x - v.x) * (x - v.x) + (y - v.y) * (y - v.y));
    return scalar(line) >= 0.0 ? dist : -dist;
  }

  /** \brief The value of a number or of a Ceres Jet. */
  static double scalar(double v) { return v; }
  template <typename J>
  static double scalar(const J& v) {
    return v.a;
  }

 private:
  /** Vertex k to vertex k + 1: what edgeDistance needs of it per point, taken once. */
  struct Edge {
    Point2 a, b;
    double ex, ey, len2;  ///< b - a and its squared length
    Point2 n;             ///< outward unit normal
  };
  std::vector<Point2> poly_;
  std::vector<Edge> edges_;
  double diameter_ = 0.0, radius_ = 0.0;
};

/** \brief Parses move_base's string form of a footprint, "[[x, y], [x, y], ...]" (costmap_2d's
 * footprint parameter given as a string). Throws std::invalid_argument saying what is wrong. */
RobotFootprint parseFootprintString(const std::string& text);

struct RobotDetectionParams {
  bool enabled = true;
  RobotFootprint footprint;
  /** A return this close (m) to a static cell of the local map is structure, not the robot. */
  double static_clearance = 0.15;
  /** Consecutive returns farther apart than this (m), or than 3 beam spacings at their range,
   * split a candidate. */
  double cluster_gap = 0.12;
  int min_points = 4;               ///< a candidate has at least this many returns
  double min_extent = 0.1;          ///< ... spans at least this (m)
  double extent_slack = 0.08;       ///< ... and at most the footprint's diameter plus this
  size_t max_candidates = 4000;     ///< per sensor, kept evenly over the run
  double max_clock_offset = 0.3;    ///< the clock offsets searched (s, both signs)
  /** The clock offset is observable only when the robot's velocities over its detections spread
   * this much (m/s, RMS about their mean; a turn counts as its rate times the footprint's
   * radius): passes in one direction at one speed cannot tell it from a shift along them, so it
   * is held at 0 (RobotTargetFit::clock_observable). */
  double clock_speed_spread = 0.1;
  double assumed_clock_std = 0.05;  ///< (s) of a clock held at 0: in the sensor's covariance
  double clock_step = 0.02;         ///< grid of that search (s); then refined
  double point_sigma = 0.05;        ///< std-dev of a return's distance to the footprint (m)
  double inlier_distance = 0.35;    ///< candidate vs trajectory gate of the search (m)
  double inlier_residual = 0.06;    ///< median distance to the outline of a robot detection (m)
  int min_detections = 15;          ///< fewer robot detections: the sensor is not fitted to them
  double min_spread = 1.0;          ///< the robot positions detected span at least this (m)
  /** Where the trajectory puts the robot in view, it is detected in at least this fraction of
   * the scans (RobotTargetFit::coverage). */
  double min_coverage = 0.7;
  /** A pose found from the static map alone (the global search) is refused when the trajectory
   * puts the robot in its line of sight in this many scans or more and the robot was detected
   * in fewer than `unseen_coverage` of them, or in half as many scans and it was never
   * detected: the robot drove through that view unseen (measured: a room sensor of the intel
   * log relocated 25 m off, 19 scans in view, none detected). */
  int min_unseen_scans = 20;
  double unseen_coverage = 0.3;
  int max_points_per_detection = 12;
  int max_detections = 300;  ///< used per sensor in a fit (evenly over the run)
  int ransac_iterations = 300;
  /** The robot's trajectory is interpolated across gaps up to this (s): the replay's has a pose
   * per scan, the companion's one per keyframe (0.25 m / 10 deg, about 0.6 s at 0.4 m/s). */
  double max_trajectory_gap = 1.0;
};

/** \brief One candidate: returns of one scan, in the sensor frame and beam order. */
struct RobotCandidate {
  double stamp = 0.0;  ///< the scan's stamp (the sensor's clock)
  std::vector<Point2> points;
  Point2 centroid;
};

/** \brief The candidates of one fixed-sensor scan against its static local map. An invalid
 * scan gives none. */
std::vector<RobotCandidate> extractRobotCandidates(const LaserScan2D& scan, const LocalMap& map,
                                                   const RobotDetectionParams& p);

/** \brief Every \a k-th of the scans \a stamps (ascending; k >= 1) into \a kept_stamps, and the
 * candidates of those scans into \a kept: coverage stays right, a scan is kept with all its
 * candidates or not at all. */
void everyKthScan(const std::vector<double>& stamps, const std::vector<RobotCandidate>& candidates,
                  size_t k, std::vector<double>& kept_stamps, std::vector<RobotCandidate>& kept);

/** \brief What a sensor keeps of its scans for the robot fit: the candidates and the stamp of
 * every scan (one with no candidate counts too: the robot was not seen there), evenly thinned
 * over the run (every 2^k-th scan once max_candidates or max_scans fill up, k growing). */
class RobotCandidateStore {
 public:
  explicit RobotCandidateStore(size_t max_candidates = 4000, size_t max_scans = 20000)
      : capacity_(max_candidates), max_scans_(max_scans) {}
  /** \brief One scan: its stamp and its candidates (maybe none). */
  void add(double stamp, std::vector<RobotCandidate>&& c);
  const std::vector<RobotCandidate>& candidates() const { return kept_; }
  /** \brief Stamps of the scans kept, ascending (with or without candidates). */
  const std::vector<double>& scanStamps() const { return stamps_; }
  size_t seen() const { return seen_; }  ///< scans given
  void clear() { kept_.clear(), stamps_.clear(), seen_ = 0, stride_ = 1; }

 private:
  size_t capacity_, max_scans_;
  std::vector<RobotCandidate> kept_;
  std::vector<double> stamps_;
  size_t seen_ = 0, stride_ = 1;
};

/** \brief The robot in the map frame at a time and, when \a velocity is given, its velocity in
 * its own frame (m/s, rad/s); null: the pose alone (the fits' searches ask for positions only).
 * Returns false where the trajectory does not reach. */
using RobotMotionAt = std::function<bool(double t, Pose2& pose, Pose2* velocity)>;

/** \brief Linear interpolation of a trajectory (stamps ascending), velocity from its neighbours;
 * false before the first or after the last stamp, or across a gap longer than \a max_gap. */
bool trajectoryMotionAt(const std::vector<std::pair<double, Pose2>>& traj, double t, Pose2& pose,
                        Pose2& velocity, double max_gap = 0.5);

/** \brief trajectoryMotionAt for many queries on one trajectory: each sample's cosine and sine
 * and each segment's relative motion computed once, so a pose costs a binary search and no
 * trigonometry (the velocity, two sines and cosines). The same values as trajectoryMotionAt,
 * bit for bit. Holds a reference to \a traj, which must outlive it and not change. */
class TrajectoryMotion {
 public:
  explicit TrajectoryMotion(const std::vector<std::pair<double, Pose2>>& traj,
                            double max_gap = 0.5);
  /** The pose at \a t, and the velocity when \a velocity is not null (RobotMotionAt's call). */
  bool operator()(double t, Pose2& pose, Pose2* velocity) const;
  /** This object as a RobotMotionAt (a reference to it: it must outlive the function). */
  RobotMotionAt function() const {
    return [this](double t, Pose2& pose, Pose2* velocity) { return (*this)(t, pose, velocity); };
  }

 private:
  bool interpolate(double t, Pose2& pose, Pose2* velocity) const;
  const std::vector<std::pair<double, Pose2>>& traj_;
  double max_gap_;
  std::vector<Transform2> frames_;  ///< per sample, its rotation taken once
  std::vector<Pose2> rel_;         ///< per segment k: sample k+1 in sample k's frame
};

/** \brief FootprintResidual's (refine/robot_target.h) geometry at doubles for the returns of
 * one candidate: the sensor's and the robot's sines and cosines once per candidate instead of
 * per return (the same arithmetic as the residual, so the same values). Also
 * FootprintBatchCost's and the sensor filters' likelihood of a sighting. */
class FootprintFrame {
 public:
  FootprintFrame(const Pose2& robot, const Pose2& velocity, const Pose2& sensor, double dt,
                 const RobotFootprint& fp);
  /** Return \a p (sensor frame) in the robot's frame at stamp + dt; with \a jacobian, its
   * derivatives (rows u, v) by the sensor's x, y, yaw and by dt. */
  Point2 inRobot(const Point2& p, double (*jacobian)[4] = nullptr) const;
  /** The sensor in the robot's frame: the outline's sides facing it are the ones it sees. */
  const Point2& viewer() const { return viewer_; }
  /** Signed distance (m, > 0 outside) of return \a p (sensor frame) to the outline's sides
   * that face the sensor. */
  double distance(const Point2& p) const;
  /** The same, and its derivatives \a grad by the sensor's x, y, yaw and by dt (the side
   * chosen on the values, differentiated along it), times \a scale (a residual's weight). */
  double distance(const Point2& p, double grad[4], double scale = 1.0) const;

 private:
  const RobotFootprint& fp_;
  double sx_, sy_, sc_, ss_;  ///< the sensor's position, cos and sin of its yaw
  double rx_, ry_, rc_, rs_;  ///< the robot's (at stamp + dt)
  double wx_, wy_, wyaw_;     ///< the robot's velocity in the map frame: d(rx, ry, ryaw) / d dt
  Point2 viewer_;
};

/** \brief Signed distance (m, > 0 outside) of one return \a p (sensor frame) to the footprint
 * outline's sides that face the sensor: FootprintResidual evaluated at \a sensor and \a dt. */
double footprintDistance(const Point2& p, const Pose2& robot, const Pose2& velocity,
                         const Pose2& sensor, double dt, const RobotFootprint& fp);

/** \brief Median |footprintDistance| (m) of returns (sensor frame), sensor at \a sensor, robot
 * at \a robot + \a velocity * dt. */
double footprintMedianDistance(const std::vector<Point2>& points, const Pose2& robot,
                               const Pose2& velocity, const Pose2& sensor, double dt,
                               const RobotFootprint& fp);

/** \brief Whether the sensor could see a robot at \a q (sensor frame): the beam towards it meets
 * no static cell of its local map \a map before the robot's body (\a body_radius short of q). */
bool inLineOfSight(const LocalMap& map, const Point2& q, double body_radius);

}  // namespace ispace_mapshare
