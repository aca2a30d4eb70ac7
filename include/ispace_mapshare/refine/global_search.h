/** \file
 * \brief Where is a fixed sensor in the robot's map, with no guess at all: its static local map
 * matched against the global map over every position and every yaw, by the multi-resolution
 * branch-and-bound of Cartographer's fast correlative scan matcher (Hess et al., ICRA 2016),
 * written here on the package's grids. Exact: the best pose on the search lattice is found; the
 * bounds only skip what cannot beat it.
 */
#pragma once

#include <memory>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/grid_map.h"

namespace ispace_mapshare {

struct GlobalSearchParams {
  double occupied = 0.65;  ///< a map cell at or above this is structure (map_server's)
  double hit_sigma = 0.1;  ///< likelihood of a point at distance d from structure: exp(-d^2/2s^2)
  double yaw_step = 0.0;   ///< (rad) 0: the map resolution over the farthest point
  int depth = 6;           ///< levels of the translation pyramid (blocks of 2^depth cells)
  /** Second mode: the best pose farther than these from the first (m, rad). */
  double separation_xy = 1.0, separation_yaw = deg2rad(20.0);
};

struct SearchCandidate {
  Pose2 pose;          ///< the sensor in the map frame
  double score = 0.0;  ///< mean likelihood of its points, in [0, 1]
  bool found = false;
};

struct GlobalSearchResult {
  SearchCandidate best, second;  ///< second: the best pose outside the first one's neighbourhood
  size_t evaluated = 0;          ///< bound or score evaluations (the search's cost)
  /** Whether the second mode scores within \a margin (a fraction) of the first. */
  bool ambiguous(double margin) const {
    return best.found && second.found && second.score >= best.score * (1.0 - margin);
  }
};

/** \brief Where to search when the pose is roughly known: translations within \a radius_xy of
 * \a center (a square), yaws within \a radius_yaw of its yaw (>= pi: every yaw). */
struct SearchWindow {
  Pose2 center;
  double radius_xy = 1.0, radius_yaw = deg2rad(10.0);
  /** Poses scoring less are of no use to the caller: the search prunes every branch whose bound
   * is below it and finds nothing (no second mode either) when nothing reaches it. */
  double min_score = 0.0;
  /** The second mode is looked for only down to this fraction of the best's score (not found
   * below it): enough to tell GlobalSearchResult::ambiguous(1 - fraction), at a fraction of
   * the cost. 0: the best second mode, whatever it scores. */
  double second_fraction = 0.0;
};

/** \brief The search's likelihood of one map, built once (its cost grows with the map's area)
 * for the searches of several sensors and for scoring given poses on the same terms. */
class GlobalSearchMap {
 public:
  /** \a margin: cells of zeros stored around the map, as far as the searches' points may fall
   * off it (a window's translations plus its points' reach): where a point falls off the
   * stored cells, the search takes a slower path (the same results). */
  GlobalSearchMap(const GridMap& map, const GlobalSearchParams& p = {}, int margin = 0);
  ~GlobalSearchMap();
  GlobalSearchMap(const GlobalSearchMap&) = delete;
  GlobalSearchMap& operator=(const GlobalSearchMap&) = delete;
  /** \brief The pose that puts \a points (the sensor's static structure, in the sensor frame)
   * on the map's structure, and the best one outside its neighbourhood. */
  GlobalSearchResult search(const std::vector<Point2>& points) const;
  /** \brief The same, on the lattice poses inside \a window only (a loop closure's candidates
   * around where the robot's path puts it). A non-finite window finds nothing. */
  GlobalSearchResult search(const std::vector<Point2>& points, const SearchWindow& window) const;
  /** \brief The score search() gives \a points at \a pose (any pose, not only the lattice's):
   * the mean likelihood, in [0, 1]. */
  double score(const std::vector<Point2>& points, const Pose2& pose) const;
  /** \brief Whether the map had no cell (nothing is found in it). */
  bool empty() const { return empty_; }
  /** \brief The same as a new GlobalSearchMap(map, p, margin) with this one's parameters, in
   * this one's memory (one per thread for many maps: the loop search's submaps). */
  void rebuild(const GridMap& map, int margin = 0);

 private:
  class Pyramid;
  GlobalSearchResult search(const std::vector<Point2>& points, const SearchWindow* window) const;
  /** The map's lattice (its cells are in the pyramid, not kept twice). */
  struct Geometry {
    double origin_x = 0.0, origin_y = 0.0, resolution = 0.1;
    int width = 0, height = 0;
  };
  Geometry map_;
  GlobalSearchParams p_;
  std::unique_ptr<Pyramid> pyr_;
  bool empty_ = true;
};

/** \brief GlobalSearchMap(map, p).search(points). */
GlobalSearchResult globalSearch(const GridMap& map, const std::vector<Point2>& points,
                                const GlobalSearchParams& p = {});

}  // namespace ispace_mapshare
