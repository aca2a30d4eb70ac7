/** \file
 * \brief A fixed sensor's pose and clock offset from its detections of the robot (the robot as
 * a calibration target, the paper's future work). The candidates of a sensor's scans
 * (core/robot_detection.h) are paired by stamp with the robot's SLAM trajectory:
 *  - without a usable guess, a RANSAC over candidate centroid <-> robot position pairs, for
 *    every clock offset of a grid, finds the rigid transform most candidates agree with;
 *  - with a guess, only the clock offset is searched;
 * then every return of the agreeing candidates is put on the robot's footprint outline (Ceres:
 * sensor pose + clock offset, Cauchy loss). People are rejected because they do not move with
 * the robot's trajectory. The same residual is used by the joint refinement.
 */
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"
#include "ispace_mapshare/core/robot_detection.h"

namespace ispace_mapshare {

/** \brief One return on the robot: its distance to the footprint's outline when the sensor is
 * at s (map frame) and the robot at `robot` (+) velocity * dt. */
struct FootprintResidual {
  FootprintResidual(const Point2& p, const Pose2& robot, const Pose2& velocity,
                    const RobotFootprint* fp, double inv_sigma)
      : p_(p), r_(robot), v_(velocity), fp_(fp), w_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* s, const T* dt, T* res) const {
    using std::cos;
    using std::sin;
    const T qx = cos(s[2]) * p_.x - sin(s[2]) * p_.y + s[0];
    const T qy = sin(s[2]) * p_.x + cos(s[2]) * p_.y + s[1];
    // The robot at the sensor's stamp + dt: moved along its own velocity (first order).
    const double c = std::cos(r_.yaw), sn = std::sin(r_.yaw);
    const T rx = r_.x + (c * v_.x - sn * v_.y) * dt[0];
    const T ry = r_.y + (sn * v_.x + c * v_.y) * dt[0];
    const T ryaw = r_.yaw + v_.yaw * dt[0];
    const T dx = qx - rx, dy = qy - ry;
    const T u = cos(ryaw) * dx + sin(ryaw) * dy, v = -sin(ryaw) * dx + cos(ryaw) * dy;
    // The sensor in the robot's frame: the body's sides that face it are the ones it sees.
    const double yaw = RobotFootprint::scalar(ryaw), cy = std::cos(yaw), sy = std::sin(yaw);
    const double ox = RobotFootprint::scalar(s[0]) - RobotFootprint::scalar(rx),
                 oy = RobotFootprint::scalar(s[1]) - RobotFootprint::scalar(ry);
    const Point2 viewer{cy * ox + sy * oy, -sy * ox + cy * oy};
    res[0] = fp_->edgeDistance(u, v, &viewer) * w_;
    return true;
  }
  Point2 p_;
  Pose2 r_, v_;
  const RobotFootprint* fp_;
  double w_;
};

/** \brief A prior on a clock offset's change \a d from \a base: (base + d) / sigma. */
struct ClockPrior {
  ClockPrior(double base, double inv_sigma) : base_(base), w_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* d, T* r) const {
    r[0] = (d[0] + base_) * w_;
    return true;
  }
  double base_, w_;
};

/** \brief A candidate paired with the robot's motion at its stamp. */
struct RobotObservation {
  const RobotCandidate* candidate = nullptr;
  Pose2 robot, velocity;
};

struct RobotTargetFit {
  bool ok = false;
  std::string message;          ///< why not ok
  bool from_search = false;     ///< from the RANSAC (no usable guess, or it gave no fit)
  Pose2 pose;                   ///< the sensor in the map frame
  /** The sensor's clock minus the robot's (s): a scan stamped t was taken at robot time
   * t - clock_offset. */
  double clock_offset = 0.0;
  double clock_offset_std = 0.0;
  /** False when the robot crossed the sensor's view in one direction at one speed (once or
   * more): an offset is then a shift along its path (the path's own jitter would pick one at
   * random, with a tiny std-dev), so the clock is held at 0 and the shift's uncertainty is the
   * assumed clock's (RobotDetectionParams::assumed_clock_std) times the robot's speed. Also held
   * at 0 (false) when the offset found explains the detections no better than 0 (as many
   * detections within 3 %, RMS within 10 %): a synced clock is the default. */
  bool clock_observable = true;
  Point2 velocity{0.0, 0.0};    ///< the robot's mean velocity over the detections (map frame, m/s)
  size_t candidates = 0;        ///< paired with the trajectory
  size_t detections = 0;        ///< of which the robot (median distance within inlier_residual)
  double rms = 0.0;  ///< of the detections' returns within 2 inlier_residual of the outline (m)
  double spread = 0.0;          ///< extent of the robot positions detected (m)
  /** Of the scans with candidates in which the trajectory puts the robot inside the area the
   * candidates span, the fraction with a detection. */
  double coverage = 0.0;
  size_t in_view_scans = 0;  ///< the scans coverage counts
  std::vector<size_t> inliers;  ///< indices into the candidates given
};

/** \brief The robot drove through a pose's view unseen (RobotDetectionParams::min_unseen_scans,
 * unseen_coverage): the fit \a v of a pose found from the static map alone refuses it. */
bool robotUnseen(const RobotTargetFit& v, const RobotDetectionParams& p);

/** \brief Whether the sensor could see a robot at \a q (sensor frame): the beam towards it
 * meets no static cell of the sensor's local map before the robot's body (\a body_radius short
 * of q). For RobotTargetFit::coverage; an absent map sees everything. */
using RobotVisible = std::function<bool(const Point2& q)>;
RobotVisible lineOfSight(const std::shared_ptr<const LocalMap>& map, double body_radius);

/** \brief Fits a sensor to its robot candidates. \a guess: the sensor's current estimate (the
 * clock offset is searched there first; if too few candidates fit and \a search, the RANSAC
 * runs). \a visible: where the sensor can see the robot (coverage counts only those scans;
 * empty = everywhere). \a scan_stamps: every scan of the sensor (RobotCandidateStore), so that
 * coverage counts the scans in which the robot was not seen at all; empty = the candidates'
 * stamps. Same input, same result (the RANSAC's random numbers are seeded). */
RobotTargetFit fitSensorToRobot(const std::vector<RobotCandidate>& candidates,
                                const RobotMotionAt& motion, const RobotDetectionParams& p,
                                const Pose2* guess = nullptr, const RobotVisible& visible = {},
                                const std::vector<double>& scan_stamps = {}, bool search = true);

}  // namespace ispace_mapshare
