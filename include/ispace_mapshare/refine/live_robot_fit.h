/** \file
 * \brief The robot's detections used while the robot maps: every few seconds of robot time, each
 * sensor with candidates is checked against the trajectory so far (refine/robot_target.h). Its
 * current estimate is kept when it explains the robot's detections (enough of them on the
 * footprint, in most of the scans that should see the robot). Otherwise the sensor is fitted to
 * them, and an ok fit starts its filter again around the fit (MapSharing::seedFromRobot), as for a
 * sensor the filter has not placed at all (no guess, or no static structure shared with the
 * robot's scans). A sensor configured with an initial guess is never seeded farther than 3 of its
 * sigmas from it. So the filters' wrong modes (a slide along a corridor, a mirror pose) are left
 * while mapping, and the SLAM's distributed-sensor term and the broadcast frames use the
 * corrected pose. The final fit and the joint refinement still run at
 * the end (refine/sharing_refinement.h).
 */
#pragma once

#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/map_sharing.h"

namespace ispace_mapshare {

struct LiveRobotFitParams {
  bool enabled = true;
  double interval = 5.0;  ///< robot time (s) between two checks of one sensor
  /** Robot time (s) between two full fits (with the search) of a placed sensor whose checks
   * agree. Both intervals double after each agreement (and each failed fit), up to
   * max_interval, and start again after a seed. */
  double full_fit_interval = 20.0;
  double max_interval = 80.0;
  /** A full fit within this of the estimate (m, rad) agrees with it: no seed. */
  double min_correction_xy = 0.1;
  double min_correction_yaw = deg2rad(2.0);
  /** The filter's prior around the fit: the live trajectory's own error is in it (measured:
   * the RBPF's ATE 0.05-0.1 m on the paper scenario). */
  double seed_sigma_xy = 0.1;
  double seed_sigma_yaw = deg2rad(2.0);
  /** A fit uses the candidates of every k-th scan, at most this many (its cost grows with them;
   * the final fit uses them all). */
  size_t max_candidates = 1000;
  /** Coarser than the final fit's (RobotDetectionParams): at most this clock grid step (s), this
   * many RANSAC iterations, and this many detections and returns per detection refined. */
  double clock_step = 0.05;
  int ransac_iterations = 150;
  int max_detections = 100;
  int max_points_per_detection = 6;
};

/** \brief Throws std::invalid_argument naming the first parameter out of range. */
void validate(const LiveRobotFitParams& p);

struct LiveRobotFitEvent {
  size_t sensor = 0;
  double stamp = 0.0;  ///< robot time of the fit
  bool ok = false;     ///< the fit passed its checks
  bool seeded = false;  ///< the filter was started again around it
  Pose2 before, pose;   ///< the estimate before, the fit
  size_t detections = 0;
  std::string message;  ///< why no fit
};

class LiveRobotFitter {
 public:
  explicit LiveRobotFitter(LiveRobotFitParams p = {});
  /** \brief The fits due at robot time \a now (each sensor at most every interval, and only
   * with new scans since its last fit), against sharing.robotTrajectory(). Returns what each
   * did. A no-op when disabled or when the sensors' detection is off. */
  std::vector<LiveRobotFitEvent> update(MapSharing& sharing, double now);
  double seconds() const { return seconds_; }  ///< wall time spent in fits
  size_t fits() const { return fits_; }
  size_t seeds() const { return seeds_; }
  const LiveRobotFitParams& params() const { return p_; }

 private:
  struct PerSensor {
    double next = -1e300;  ///< robot time of the next check
    double interval = 0.0;
    double next_full = -1e300, full_interval = 0.0;  ///< of the next full fit
    size_t seen = 0;  ///< the sensor's scans at its last fit
  };
  LiveRobotFitParams p_;
  std::vector<PerSensor> s_;
  double seconds_ = 0.0;
  size_t fits_ = 0, seeds_ = 0;
};

}  // namespace ispace_mapshare
