/** \file
 * \brief SLAM metrics against ground truth: the absolute trajectory error (unaligned, and after
 * the best SE(2) alignment) and the relations metric of Kuemmerle et al. (Autonomous Robots
 * 2009), the one the published 2D-SLAM comparisons use (GMapping, graph mapping; Hess et al.,
 * ICRA 2016 for Cartographer).
 */
#pragma once

#include <string>
#include <vector>

#include "ispace_mapshare/io/trajectory_io.h"

namespace ispace_mapshare {

/** \brief One relation: the true motion from the pose at t1 to the pose at t2 (in t1's frame). */
struct Relation {
  double t1 = 0.0, t2 = 0.0;
  Pose2 delta;
};

/** \brief Reads a relations file: "t1 t2 x y z roll pitch yaw" per line (z, roll, pitch
 * ignored; '#' comments). Throws ConfigError naming file and line on a malformed line. */
std::vector<Relation> loadRelations(const std::string& path);

/** \brief \a traj ordered by stamp (what nearestPose needs; a TUM file need not be). */
std::vector<TimedPose> sortedByStamp(std::vector<TimedPose> traj);

/** \brief The pose of \a traj (sorted by stamp) nearest to \a t within \a tol s, or nullptr. */
const TimedPose* nearestPose(const std::vector<TimedPose>& traj, double t, double tol);

struct AteResult {
  size_t matched = 0;         ///< estimated poses with a ground truth within the tolerance
  double rmse = 0.0;          ///< unaligned (both in the map frame = the robot's start)
  double aligned_rmse = 0.0;  ///< after the SE(2) transform that minimises it (Umeyama, no scale)
  double max = 0.0;           ///< unaligned
};

/** \brief RMS of the distances from \a est[k] to \a truth[k] after the SE(2) transform that
 * minimises it (rigidFit); 0 without points. */
double alignedRmse(const std::vector<Point2>& est, const std::vector<Point2>& truth);

/** \brief ATE of \a est against \a truth (nearest stamp within \a tol s). */
AteResult absoluteTrajectoryError(const std::vector<TimedPose>& est,
                                  const std::vector<TimedPose>& truth, double tol = 0.02);

struct RelationsResult {
  size_t used = 0, total = 0;  ///< relations whose both stamps are on the trajectory / all
  double trans_mean = 0.0, trans_std = 0.0;       ///< |translation error| (m)
  double rot_mean = 0.0, rot_std = 0.0;           ///< |rotation error| (deg)
  double trans_sq_mean = 0.0, rot_sq_mean = 0.0;  ///< squared errors (m^2, deg^2), also published
  double coverage() const { return total ? static_cast<double>(used) / total : 0.0; }
};

/** \brief The relations metric of \a est: for each relation, the estimated motion between the
 * poses at its two stamps (nearest within \a tol s) against the relation's. */
RelationsResult relationsError(const std::vector<TimedPose>& est, const std::vector<Relation>& rel,
                               double tol = 0.05);

/** \brief Relations from a ground-truth trajectory: every pair of poses \a step apart, plus
 * \a random_pairs random pairs (seeded): the metric of a log whose truth is a trajectory. */
std::vector<Relation> relationsFromTrajectory(const std::vector<TimedPose>& truth, size_t step,
                                              size_t random_pairs, uint64_t seed = 1);

/** \brief Relations like the published files' (Kuemmerle et al. 2009: intel's longest is 2.1 m,
 * freiburg-079's 2.9 m): every pair of distinct poses of \a truth that lie within \a max_dist m
 * of each other, consecutive ones and revisits alike, so the metric measures the map's local
 * consistency wherever the robot passed, not the drift over the whole building. More than
 * \a max_pairs such pairs: that many drawn at random (seeded). */
std::vector<Relation> localRelationsFromTrajectory(const std::vector<TimedPose>& truth,
                                                   double max_dist, size_t max_pairs,
                                                   uint64_t seed = 1);

}  // namespace ispace_mapshare
