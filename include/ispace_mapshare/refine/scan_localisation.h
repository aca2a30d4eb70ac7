/** \file
 * \brief The robot's poses between the refined keyframes, each scan matched against them.
 *
 * The joint refinement moves the keyframes only (the scans the RBPF ran on, every 0.25 m or
 * 10 deg); the poses in between were the odometry from the last keyframe, moved rigidly with it
 * (correctTrajectory). Real wheel odometry is worse than that over a keyframe's stretch:
 * measured on freiburg-079, the robot's own odometry between consecutive scans differs from the
 * corrected trajectory by 1.07 deg on average (p95 3.3 deg), so a pose 3 scans after a keyframe
 * is ~2 deg off, and two thirds of the trajectory's poses are such poses. Here every scan between
 * two keyframes is matched, point-to-line (the joint refinement's correspondences and Cauchy
 * loss, its coarse-to-fine gates up to 0.15 m), against the scans of the keyframes before and
 * after it, both held at their refined poses, from its pose moved with the keyframe before (the
 * odometry from it), with that as a prior (localise_prior_scale times the motion model's
 * std-devs over the stretch from that keyframe). A point is used only where both keyframes saw
 * one surface there (a person walking by is not one, and dragged the scans with them). A scan
 * with less than a quarter of its points matched so keeps the odometry's pose.
 */
#pragma once

#include <array>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/refine/joint_refinement.h"

namespace ispace_mapshare {

/** \brief One robot scan as localiseScans uses it: its stamp and 2 x points_per_scan of its
 * points (evenly by beam), each with the normal of its line ((0, 0): none), base_link, in single
 * precision (x, y, nx, ny): 2.9 kB a scan, a sixth of a 1081-beam scan's points (what a
 * recording of an hour at 40 Hz would have kept: 2.5 GB). */
struct TimedScan {
  double stamp = 0.0;
  std::vector<std::array<float, 4>> sources;
  /** From \a points (base_link, in beam order) with \a p's points_per_scan, normal_radius and
   * max_line_rms. */
  static TimedScan of(double stamp, const std::vector<Point2>& points, const JointRefineParams& p);
};

/** \brief What localiseScans did. */
struct ScanLocalisationCounts {
  size_t between = 0;    ///< trajectory poses strictly between two keyframes, with a scan
  size_t localised = 0;  ///< of them, matched (the rest keep the odometry's pose)
  double seconds = 0.0;
};

/** \brief \a traj (the SLAM's, stamps ascending) corrected by the keyframes (stamps
 * \a keyframes[k].stamp ascending, scans in base_link, poses \a kf_before in \a traj and
 * \a kf_after refined) as correctTrajectory does, then every pose strictly between two
 * keyframes whose stamp has a scan in \a scans (stamps ascending) matched against those two
 * keyframes' scans (see the file comment). Parameters from \a p (the same as for TimedScan::of):
 * the gates up to 0.15 m, point_sigma, normal_radius, max_line_rms,
 * max_normal_angle, the odometry's noise (odom_a*, odom_min_std_*) times localise_prior_scale
 * for the prior, threads. Poses outside the keyframes' stretch, and the keyframes', are as
 * correctTrajectory leaves them. Throws std::invalid_argument when \a keyframes and the poses
 * differ in size or localise_prior_scale is not > 0, or when \a targets (the keyframes'
 * scans as targets, built here when not given) are not those keyframes'. The same result for
 * any number of threads. */
std::vector<std::pair<double, Pose2>> localiseScans(
    const std::vector<std::pair<double, Pose2>>& traj, const std::vector<RefineKeyframe>& keyframes,
    const std::vector<Pose2>& kf_before, const std::vector<Pose2>& kf_after,
    const std::vector<TimedScan>& scans, const JointRefineParams& p,
    ScanLocalisationCounts* counts = nullptr, const KeyframeTargets* targets = nullptr);

}  // namespace ispace_mapshare
