/** \file
 * \brief mapshare_import: a CARMEN log (plain or gzip) into the package's bag layout (/scan in
 * `laser`, /tf odom -> base_link, /tf_static base_link -> laser), so that mapshare_replay and the
 * nodes run on real recordings. A "corrected" log (the SLAM benchmarks' logs: the laser poses are
 * the corrected trajectory) gives ground_truth.tum and, as the bag's odometry, the robot's own when
 * the log keeps it (recoverLogOdometry), else a synthesised drifting one (seeded; the model is in
 * the usage text).
 */
#pragma once

#include <vector>

#include "ispace_mapshare/io/carmen_log.h"
#include "ispace_mapshare/io/trajectory_io.h"

namespace ispace_mapshare {

/** \brief The drifting odometry of a corrected log: per step of true motion (dx, dy, dyaw) in
 * the previous frame, (dx, dy) * (1 + scale) + N(0, 0.002 m + 0.01 * |step|) and dyaw + drift *
 * |step| + N(0, 0.05 deg + 0.01 * |dyaw|); scale = +-trans_pct / 100 and drift = +-rot_deg_per_m
 * per metre, their signs drawn from the seed. */
struct OdometryNoise {
  double trans_pct = 1.5;
  double rot_deg_per_m = 0.8;
};
std::vector<Pose2> synthesiseOdometry(const std::vector<Pose2>& truth, const OdometryNoise& n,
                                      uint64_t seed);

/** \brief The whole command line tool; returns the process exit code. */
int runImportTool(int argc, char** argv);

}  // namespace ispace_mapshare
