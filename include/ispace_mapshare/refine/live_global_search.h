/** \file
 * \brief The global search (refine/global_search.h) while the robot maps: every few seconds of
 * robot time, each sensor configured without an initial guess, and not yet placed by the
 * robot's detections, has its static local map searched in the robot's map as it is then. When
 * the filter's own pose explains the map (it scores within keep_ratio of the search's best) it is
 * kept; otherwise the filter starts again around the search's best mode, unless a second mode
 * scores nearly as well (ambiguous: nothing is seeded, the filter and the robot's detections
 * decide). So a sensor without a guess is placed as soon as the robot has mapped its
 * surroundings, not only at the end, and again when a grown map moves the best mode. Interval
 * doubling while the pose is kept bounds the cost (one search: 0.04 s median on a 44 x 20 m map
 * at 0.1 m).
 */
#pragma once

#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/map_sharing.h"
#include "ispace_mapshare/refine/global_search.h"

namespace ispace_mapshare {

struct LiveGlobalSearchParams {
  bool enabled = true;
  /** Robot time (s) between two searches for one sensor; doubles while its pose is kept, up to
   * max_interval, and starts again after a seed. */
  double interval = 10.0;
  double max_interval = 80.0;
  /** A local map with fewer static cells is not searched yet (too little to tell places). */
  int min_static_cells = 30;
  /** The best mode's score (mean likelihood of the static cells, [0, 1]) below which nothing is
   * seeded: the sensor's surroundings are not in the robot's map yet. */
  double min_score = 0.7;
  /** The filter's pose is kept when it scores at least this fraction of the best mode. */
  double keep_ratio = 0.9;
  /** A second mode (1 m / 20 deg from the best) scoring at least this fraction of the best
   * makes the search ambiguous: nothing is seeded (0.95: the final search's 5 % margin,
   * RelocationParams::ambiguity_margin; at 0.9, a sensor facing the L-shaped room's corner, whose
   * 90-deg-turned pose scores 0.905 of the right one, would be left unplaced). */
  double ambiguity_ratio = 0.95;
  /** The filter's prior around the best mode (m, rad): the search lattice's step and the live
   * map's own error. */
  double seed_sigma_xy = 0.1;
  double seed_sigma_yaw = deg2rad(2.0);
  GlobalSearchParams search;
};

/** \brief Throws std::invalid_argument naming the first parameter out of range. */
void validate(const LiveGlobalSearchParams& p);

struct LiveSearchEvent {
  size_t sensor = 0;
  double stamp = 0.0;      ///< robot time of the search
  bool seeded = false;     ///< the filter was started again around the best mode
  bool ambiguous = false;  ///< the second mode scored within ambiguity_ratio of the best
  std::vector<Pose2> modes;  ///< what was seeded (the best mode; empty if nothing)
  /** The search's best (0 when nothing reaches min_score: the search prunes below it), the
   * filter's pose. */
  double best_score = 0.0, current_score = 0.0;
  Pose2 before;            ///< the sensor's estimate before
};

/** \brief The searches due at one time, self-contained (copies of the map and of the sensors'
 * static cells): run() needs nothing else, so a node runs it on a worker thread while its
 * callbacks go on, and hands the result to LiveGlobalSearcher::apply() on its own thread. */
struct LiveSearchJob {
  double stamp = 0.0;  ///< robot time the searches were due
  GridMap map;
  struct Sensor {
    size_t index = 0;
    std::vector<Point2> points;  ///< its static cells' centroids (sensor frame)
  };
  std::vector<Sensor> sensors;
  GlobalSearchParams search;
  SearchWindow window;  ///< the whole map, pruned below min_score / ambiguity_ratio
  bool empty() const { return sensors.empty(); }
};

/** \brief What run() found: per sensor of the job, in its order, the search's result; the search
 * map, to score the sensor's pose when the result is applied; the wall time. */
struct LiveSearchOutcome {
  double stamp = 0.0;
  std::vector<std::pair<size_t, GlobalSearchResult>> results;
  std::vector<std::vector<Point2>> points;
  std::shared_ptr<const GlobalSearchMap> map;
  double seconds = 0.0;
};

class LiveGlobalSearcher {
 public:
  explicit LiveGlobalSearcher(LiveGlobalSearchParams p = {});
  /** \brief The searches due at robot time \a now, run and applied at once: apply(run(plan())).
   * \a robot_map is called at most once, only when a search is due (the robot's map as it is
   * now). A no-op when disabled. */
  std::vector<LiveSearchEvent> update(MapSharing& sharing, double now,
                                      const std::function<GridMap()>& robot_map);
  /** \brief The searches due at \a now (empty: none, or no map yet). The sensors in it are not
   * planned again until their outcome is applied. */
  LiveSearchJob plan(const MapSharing& sharing, double now,
                     const std::function<GridMap()>& robot_map);
  /** \brief The job's searches; thread-safe (touches nothing but the job). */
  static LiveSearchOutcome run(const LiveSearchJob& job);
  /** \brief Seeds the filters from \a outcome, as update() does, with each sensor as it is now:
   * one placed meanwhile by the robot's detections, finalized or refined is left alone, and the
   * filter's current pose is the one scored against the best mode. */
  std::vector<LiveSearchEvent> apply(MapSharing& sharing, const LiveSearchOutcome& outcome);
  /** \brief The job in flight gives no outcome (its search failed): its sensors can be planned
   * again, at their next time. */
  void abandon() {
    for (PerSensor& ps : s_) ps.planned = false;
  }
  double seconds() const { return seconds_; }  ///< wall time spent (map and searches)
  size_t searches() const { return searches_; }
  size_t seeds() const { return seeds_; }
 private:
  /** Sensor \a i's search would be useful now (its state, not its schedule). */
  static bool wanted(const MapSharing& sharing, size_t i);
  struct PerSensor {
    double next = -1e300;
    double interval = 0.0;
    bool planned = false;  ///< in a job whose outcome is not applied yet
  };
  LiveGlobalSearchParams p_;
  std::vector<PerSensor> s_;
  double seconds_ = 0.0;
  size_t searches_ = 0, seeds_ = 0;
};

}  // namespace ispace_mapshare
