/** \file
 * \brief The improved proposal of grid-based FastSLAM (Grisetti et al., IEEE T-RO 2007), for one
 * particle: the scan is matched against that particle's own map starting from the odometry
 * prediction, the match is fused with the motion model, and the particle is drawn from the
 * result (SlamEngine then weighs it as MRPT does, by the multi-map likelihood at the draw).
 *
 * Here the match maximises the log-posterior f(x) = log p(z | x, map) + log p(x | x', u) by hill
 * climbing from the prediction, and the Gaussian around the optimum comes from the Hessian of f
 * (central differences): along a corridor, where the scan says nothing, the Hessian is the
 * motion prior's and the particle keeps the odometry along it, instead of sliding as a match
 * without the odometry does (MRPT's ICP "optimal" proposal).
 */
#pragma once

#include <Eigen/Core>
#include <functional>
#include <random>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

struct ProposalParams {
  bool enabled = true;
  double step_xy = 0.05;              ///< first hill-climbing step (m), halved `refinements` times
  double step_yaw = deg2rad(1.0);     ///< (rad)
  int refinements = 5;
  int max_iterations = 60;            ///< likelihood evaluations budget of the climb, per level
  double hessian_xy = 0.02;           ///< central-difference steps of the Hessian (m)
  double hessian_yaw = deg2rad(0.5);  ///< (rad)
  double min_std_xy = 0.002;          ///< floor of the proposal's standard deviations (m)
  double min_std_yaw = deg2rad(0.05);
  /** The scan matches when at least this fraction of its points lies near the particle's map
   * structure at the optimum; otherwise the particle is drawn from the motion model (an empty
   * or unknown map, a new room). */
  double min_match_fraction = 0.3;
  /** What the scan is matched against: the last `reference_scans` keyframe scans, placed by the
   * particle's own path, as a distance field of `field_resolution` cells (point-to-line along each
   * point's surface within [tangent_reach, max_tangent_reach]), through a hit model of std-dev `match_sigma` capped at
   * `match_max_distance`, for scan points within `match_range`, every `stride`-th point. */
  int reference_scans = 10;
  double field_resolution = 0.05;
  double tangent_reach = 0.1;       ///< smallest reach of a reference element along its surface
  double max_tangent_reach = 0.5;   ///< largest (sparse returns at grazing angles)
  double match_sigma = 0.015;
  double match_max_distance = 0.2;
  double match_range = 12.0;
  int stride = 2;
  /** Scan points within this of the scan's farthest return are not matched: the reference scans,
   * taken behind, do not cover them yet, and they would pull every particle back. */
  double edge_margin = 0.5;
  /** A window search for odometry outside the climb's reach: real wheel odometry between two
   * scans of a sparse recording is off by up to 10 deg and 0.2 m (measured on the SLAM
   * benchmarks' logs with their own odometry), far outside the hill climb's basin (the hit model
   * is flat beyond match_max_distance, 0.4 m at 5 m for 5 deg). When the climb's optimum matches
   * less than `search_below` of the points, f is evaluated on a grid of +-`search_xy` (step
   * `search_xy_step`) and +-`search_yaw` (step `search_yaw_step`) around the prediction, the
   * climb restarts from the best cell and the higher of the two optima is kept. The posterior is
   * the same (the motion prior stays at the prediction): only its optimiser looks farther. The
   * grid scores every `search_stride`-th scan point (of those matched), the climb all of them.
   * search_xy = search_yaw = 0: off. */
  double search_below = 0.8;
  double search_xy = 0.3;
  double search_xy_step = 0.05;
  double search_yaw = deg2rad(12.0);
  double search_yaw_step = deg2rad(1.0);
  int search_stride = 8;
  /** Slips between two steps: each scan between them is matched against the previous scan
   * (one scan, not the particles' maps) at the pose the wheels give it. Where that pose matches
   * less than `track_below` of its points, the scan is fitted there (the window search
   * included, over +-`track_search_yaw` instead of search_yaw) with the wheels' motion model
   * widened by track_min_std_*, and its pose replaces the wheels' when it matches at least
   * `track_accept` and leaves unmatched at most 1 - `track_min_gain` of what the wheels' pose
   * left; the odometry the next steps predict from is the chain of those poses. Between two
   * steps a recording's wheels can drift beyond the window above (measured on a real log: 0.1 m
   * per scan forward while the robot backed up 0.1 m, for 25 scans: 0.6 m by each step), and
   * between two scans of a sparse one turn the wrong way (belgioioso: 5.3 deg one way where the
   * robot turned 8.5 deg the other; at +-12 deg the fit stopped at the window's edge, at +-20
   * deg it found 9.5 deg with 0.888 of the points matched). */
  bool track_scans = false;
  double track_min_std_xy = 0.05;         ///< m, added to the motion model's std-dev
  double track_min_std_yaw = deg2rad(1.0);
  double track_below = 0.9;
  double track_accept = 0.85;
  double track_min_gain = 0.5;
  double track_search_yaw = deg2rad(20.0);
  /** Refine and take the covariance from Gauss-Newton on the point-to-surface residuals (true)
   * or from central differences of the log-likelihood (false). */
  bool gauss_newton = false;
  int gauss_newton_iterations = 3;
  /** The scan's information is divided by this: neighbouring returns are not independent (the
   * same wall, the same map error), so the plain sum would be overconfident. */
  double information_divisor = 10.0;
  /** Threads matching the particles (0 = one per core). The draws and weights stay in particle
   * order on one thread: same seed, same result whatever the count. */
  int threads = 0;
};

/** \brief The Gaussian proposal of one particle. */
struct ProposalGaussian {
  Pose2 mean;                                     ///< the fused optimum x*
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  int evaluations = 0;                            ///< log-likelihood calls used
  double value = 0.0;                             ///< log-posterior at the climb's optimum
};

/** \brief log N(x; mean, cov) over (x, y, yaw) with the yaw difference wrapped, up to the
 * normalising constant. */
double logGaussian(const Pose2& x, const Pose2& mean, const Eigen::Matrix3d& inv_cov);

/** \brief Gauss-Newton terms of the scan at a pose: H (information) and g (gradient of the
 * half squared residuals), both over (x, y, yaw). */
using GaussNewtonTerms = std::function<void(const Pose2&, Eigen::Matrix3d&, Eigen::Vector3d&)>;

/** \brief Fits the proposal for one particle: \a loglik is the scan's log-likelihood at a pose of
 * the map frame, \a predicted the odometry prediction, \a motion_cov its covariance (map
 * frame). With \a gauss_newton the optimum is refined by Gauss-Newton on the scan's residuals
 * plus the motion prior and the covariance is the inverse of their information (exact along a
 * degenerate direction: the prior's); without, both come from central differences of
 * \a loglik. */
ProposalGaussian fitProposal(const std::function<double(const Pose2&)>& loglik,
                             const Pose2& predicted, const Eigen::Matrix3d& motion_cov,
                             const ProposalParams& p, const GaussNewtonTerms& gauss_newton = {});

/** \brief fitProposal(), then, when its optimum matches less than ProposalParams::search_below of
 * the points (\a matched: the fraction at a pose), the window search (searchWindow) on
 * \a coarse_loglik (fewer points: search_stride) and a climb on \a loglik from its best cell; the
 * optimum of higher log-posterior is returned. */
ProposalGaussian fitProposalSearching(const std::function<double(const Pose2&)>& loglik,
                                      const std::function<double(const Pose2&)>& coarse_loglik,
                                      const std::function<double(const Pose2&)>& matched,
                                      const Pose2& predicted, const Eigen::Matrix3d& motion_cov,
                                      const ProposalParams& p,
                                      const GaussNewtonTerms& gauss_newton = {});

/** \brief The best cell of the window search (ProposalParams::search_*) of the log-posterior
 * loglik + log N(predicted, motion_cov) around \a predicted; \a evaluations grows by the cells. */
Pose2 searchWindow(const std::function<double(const Pose2&)>& loglik, const Pose2& predicted,
                   const Eigen::Matrix3d& motion_cov, const ProposalParams& p, int& evaluations);

/** \brief Draws a pose from N(mean, cov). */
Pose2 samplePose(const Pose2& mean, const Eigen::Matrix3d& cov, std::mt19937_64& rng);

/** \brief \a cov with std-devs \a std_xy (x and y) and \a std_yaw added in quadrature. */
Eigen::Matrix3d addStdFloors(Eigen::Matrix3d cov, double std_xy, double std_yaw);

/** \brief The motion model's covariance in the map frame for a particle at heading \a yaw, from
 * the covariance \a local in the frame of the previous pose. */
Eigen::Matrix3d rotateCovariance(const Eigen::Matrix3d& local, double yaw);

}  // namespace ispace_mapshare
