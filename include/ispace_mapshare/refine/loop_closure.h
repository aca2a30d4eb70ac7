/** \file
 * \brief The loop closures the robot's SLAM missed, found and closed before the joint refinement.
 *
 * The RBPF's proposal matches each scan against the last few keyframes its particle placed, so
 * its path is locally accurate and drifts over a long loop (measured on real recordings: the
 * relative pose of two keyframes that see the same place, on different passes, 0.4-4.9 m and up
 * to 17 deg off). The refinement's own scan pairs only reach 3 m / 0.3 m, so it could not
 * close those loops. Here, for a keyframe j and an earlier keyframe i within the path's drift of
 * it, j's scan is matched against a submap of i's neighbours (the branch-and-bound of
 * refine/global_search.h, inside a window that grows with the distance travelled between them).
 * A match counts when it scores well, has no second mode close to it, and j's neighbours fit at
 * the same correction. The closures and the path's own relative poses then form a pose graph
 * (Ceres, a Cauchy loss on the closures; a closure the graph cannot agree with is dropped and the
 * graph solved again). When a kept closure shows a loop the path missed, the graph's solution is
 * the refinement's start and the kept closures are among its loop pairs; otherwise the path is
 * left as it is.
 */
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

struct RefineKeyframe;

struct LoopSearchParams {
  bool enabled = true;
  /** Submap cells (m) of the search (the ICP after it is exact); 0 = from the scans' reach:
   * their 90th-percentile range (within max_range) / 75, from 0.1 to 0.2 m. At 0.2 m the
   * real logs (intel, aces, fhw, belgioioso) gave the same paths as at 0.1 m at a third of the
   * cost; a 5 m laser's loops need 0.1 m (at 0.2 m the test's block world found none). */
  double resolution = 0.0;
  int submap_keyframes = 5;  ///< keyframes on each side of i placed in its submap
  int min_index_gap = 15;    ///< i and j this many keyframes apart at least
  /** The window around the path's relative pose: radius_min + radius_per_m x the path's length
   * between i and j, at most radius_max (m); yaw likewise (rad). */
  double radius_min = 1.0, radius_per_m = 0.03, radius_max = 8.0;
  double yaw_min = deg2rad(5.0), yaw_per_m = deg2rad(0.1), yaw_max = deg2rad(20.0);
  /** i is a candidate for j when the path puts them within the window's radius + this (m). */
  double overlap_distance = 2.5;
  int candidates = 2;      ///< per searched keyframe j, from different passes
  int stride = 2;          ///< every stride-th keyframe j is searched
  double max_range = 15.0;  ///< scan points farther than this (m) are not matched
  int points = 150;         ///< scan points matched, evenly by beam
  double min_score = 0.55;  ///< the search's score (mean hit likelihood) of an accepted match
  double ambiguity = 0.05;  ///< a second mode within this fraction of the best: not accepted
  double sigma_xy = 0.05, sigma_yaw = deg2rad(1.0);  ///< a closure's std-devs in the graph
  /** The path's own relative poses: std-dev base + per metre (per radian) travelled. */
  double chain_sigma_xy = 0.02, chain_sigma_xy_per_m = 0.02;
  double chain_sigma_yaw = deg2rad(0.5), chain_sigma_yaw_per_rad = 0.02;
  double max_outlier = 3.0;  ///< a closure whose residual exceeds this many std-devs is dropped
  /** A kept closure that the path is this far from (m, rad) is a loop the path missed. With
   * none, the path is left as it is. Measured (scripts/bench refine and buildings): at 0.3 m /
   * 2 deg the graph moved 3 of 50 paper runs and 4 of 20 random buildings; at 0.1 m / 1 deg
   * 47 and 20, and the buildings' refined ATE fell from 0.015 / 0.022 m (median / max) to
   * 0.011 / 0.018 m, every observable sensor within 0.03 m in 20 runs instead of 19; the paper
   * runs with every sensor within 0.02 m / 0.3 deg went from 88 to 86 %. */
  double missed_xy = 0.1, missed_yaw = deg2rad(1.0);
  /** Searches at most: the first where the path puts the keyframes, each next one (the pairs
   * not searched yet) where the graph's solution puts them, while it closes loops the path
   * missed and finds closures (a revisit farther off than a window's reach is a candidate only
   * once the loops before it are closed). */
  int searches = 3;
  int threads = hardwareThreads();  ///< the submaps searched at once (default: one per core)
};

struct LoopClosure {
  size_t i = 0, j = 0;
  Pose2 relative;      ///< j in i's frame, as matched
  double score = 0.0;  ///< of j's scan; its neighbours' mean in neighbours
  double neighbours = 0.0;
  bool used = false;   ///< kept by the pose graph
  bool missed = false;  ///< kept, and the path was missed_xy / missed_yaw or more from it
};

/** \brief What a loop search did, as the refinement reports it: (i, j) pairs searched, matches
 * accepted, of them kept by the pose graph, of those loops the path missed, its time (s). */
struct LoopSearchCounts {
  size_t searched = 0, matches = 0, closures = 0, missed = 0;
  double seconds = 0.0;
  int searches = 0;  ///< searches whose matches the graph solved
};

struct LoopSearchResult {
  std::vector<Pose2> poses;  ///< the keyframes after the graph (the input's when none is used)
  std::vector<LoopClosure> closures;  ///< accepted matches, used or dropped by the graph
  size_t searched = 0;                ///< (i, j) pairs searched
  size_t used = 0;                    ///< closures kept by the graph
  size_t missed = 0;                  ///< of them, loops the path missed (poses moved only then)
  int searches = 0;                   ///< searches whose matches the graph solved
  double seconds = 0.0;
  /** Why nothing was searched when the input is not finite (nonFiniteInput's reason), else "". */
  std::string skipped;
  LoopSearchCounts counts() const {
    return {searched, closures.size(), used, missed, seconds, searches};
  }
};

/** \brief Throws std::invalid_argument naming the first parameter out of range (inline: the
 * SLAM library checks an ini's [JointRefinement] without linking this one). */
inline void validateLoopSearchParams(const LoopSearchParams& p) {
  const std::pair<const char*, double> positive[] = {
      {"radius_max", p.radius_max},
      {"yaw_max", p.yaw_max},         {"max_range", p.max_range},
      {"sigma_xy", p.sigma_xy},       {"sigma_yaw", p.sigma_yaw},
      {"chain_sigma_xy", p.chain_sigma_xy}, {"chain_sigma_yaw", p.chain_sigma_yaw},
      {"max_outlier", p.max_outlier}, {"missed_xy", p.missed_xy}, {"missed_yaw", p.missed_yaw}};
  for (const auto& [name, v] : positive)
    if (!(v > 0.0) || !std::isfinite(v))
      throw std::invalid_argument(std::string("loop search: ") + name +
                                  " must be finite and > 0");
  if (!(p.resolution >= 0.0) || !std::isfinite(p.resolution))
    throw std::invalid_argument("loop search: resolution must be finite and >= 0 (0 = auto)");
  if (p.submap_keyframes < 0 || p.min_index_gap < 1 || p.candidates < 1 || p.stride < 1 ||
      p.points < 10 || !(p.radius_min >= 0) || !(p.radius_per_m >= 0) || !(p.yaw_min >= 0) ||
      !(p.yaw_per_m >= 0) || !(p.overlap_distance >= 0) || !(p.min_score > 0 && p.min_score < 1) ||
      !(p.ambiguity >= 0 && p.ambiguity < 1) || !(p.chain_sigma_xy_per_m >= 0) ||
      !(p.chain_sigma_yaw_per_rad >= 0) || p.threads < 1 || p.searches < 1)
    throw std::invalid_argument(
        "loop search: submap_keyframes >= 0, min_index_gap, candidates, stride, searches, "
        "threads >= 1, points >= 10, radius/yaw terms and overlap_distance >= 0, "
        "min_score in (0, 1), "
        "ambiguity in [0, 1)");
}

/** \brief What is wrong with \a closures for a path of \a keyframes keyframes, e.g. "closure 3
 * (12 - 400) is not of 200 keyframes" (each needs i < j < keyframes and a finite relative pose),
 * or "" when nothing is. */
std::string closureProblem(const std::vector<LoopClosure>& closures, size_t keyframes);

/** \brief The loop search's pose graph: the path's relative poses between consecutive
 * keyframes (chain_sigma_*) and the closures (sigma_xy / sigma_yaw, Cauchy), the first keyframe
 * fixed. Drops the closures the solution disagrees with by more than max_outlier std-devs
 * (LoopClosure::used false) and solves again, until none is dropped. Returns the keyframes'
 * poses as given when no closure is kept. Throws std::invalid_argument on closures that are not
 * of these keyframes (closureProblem). */
std::vector<Pose2> solveLoopGraph(const std::vector<RefineKeyframe>& keyframes,
                                  std::vector<LoopClosure>& closures,
                                  const LoopSearchParams& params = {});

/** \brief Finds and closes the loops of \a keyframes (their poses are the path). Never throws on
 * data: no candidate or no accepted closure returns the poses as given; so does a keyframe whose
 * pose, odometry or stamp is not finite (with the reason in `skipped`). Throws
 * std::invalid_argument on parameters out of range. */
LoopSearchResult closeLoops(const std::vector<RefineKeyframe>& keyframes,
                            const LoopSearchParams& p = {});

}  // namespace ispace_mapshare
