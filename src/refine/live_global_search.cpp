#include "ispace_mapshare/refine/live_global_search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "detail.h"

namespace ispace_mapshare {

void validate(const LiveGlobalSearchParams& p) {
  const auto positive = [](double v, const char* name) {
    refine_detail::requirePositive("live global search", v, name);
  };
  const auto fraction = [](double v, const char* name) {
    if (!(v > 0.0 && v <= 1.0))
      throw std::invalid_argument(std::string("live global search: ") + name +
                                  " must be in (0, 1]");
  };
  positive(p.interval, "interval");
  positive(p.max_interval, "max_interval");
  positive(p.seed_sigma_xy, "seed_sigma_xy");
  positive(p.seed_sigma_yaw, "seed_sigma_yaw");
  fraction(p.min_score, "min_score");
  fraction(p.keep_ratio, "keep_ratio");
  fraction(p.ambiguity_ratio, "ambiguity_ratio");
  if (p.max_interval < p.interval)
    throw std::invalid_argument("live global search: max_interval must be >= interval");
  if (p.min_static_cells < 3)
    throw std::invalid_argument("live global search: min_static_cells must be >= 3");
}

LiveGlobalSearcher::LiveGlobalSearcher(LiveGlobalSearchParams p) : p_(p) { validate(p_); }

std::vector<LiveSearchEvent> LiveGlobalSearcher::update(MapSharing& sharing, double now,
                                                        const std::function<GridMap()>& robot_map) {
  std::vector<LiveSearchEvent> out;
  if (!p_.enabled || !std::isfinite(now) || !robot_map) return out;
  s_.resize(sharing.size());
  std::unique_ptr<GlobalSearchMap> gsm;  // built once, when the first search is due
  Calibration cal;                        // read then too; sensor i's entry before its seed
  // The whole map, every yaw, pruned below what the decisions below need: a best mode under
  // min_score seeds nothing, a second one under ambiguity_ratio of the best does not matter.
  SearchWindow whole;
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < sharing.size(); ++i) {
    PerSensor& ps = s_[i];
    const SensorStatus& st = sharing.status(i);
    const auto lm = sharing.localMap(i);
    if (st.config.has_initial_pose || st.robot_seeds > 0 || st.finalized || st.refined || !lm ||
        now < ps.next || static_cast<int>(lm->staticCells().size()) < p_.min_static_cells)
      continue;
    if (ps.interval <= 0.0) ps.interval = p_.interval;
    if (!gsm) {
      const GridMap m = robot_map();
      gsm = std::make_unique<GlobalSearchMap>(m, p_.search);
      if (gsm->empty()) break;  // no map yet: nothing is due before the next call
      cal = sharing.calibration();
      const double w = m.width * m.resolution, h = m.height * m.resolution;
      whole = {{m.origin_x + 0.5 * w, m.origin_y + 0.5 * h, 0.0}, 0.5 * std::hypot(w, h) + m.resolution,
               kPi, p_.min_score, p_.ambiguity_ratio};
    }
    std::vector<Point2> pts;
    pts.reserve(lm->staticCells().size());
    for (const StaticCell& c : lm->staticCells()) pts.push_back(c.centroid);
    const GlobalSearchResult r = gsm->search(pts, whole);
    ++searches_;
    LiveSearchEvent e;
    e.sensor = i;
    e.stamp = now;
    e.before = cal.sensors.at(i).pose;
    e.best_score = r.best.found ? r.best.score : 0.0;
    const bool placed = st.placed();
    e.current_score = placed ? gsm->score(pts, e.before) : 0.0;
    const bool keep = placed && e.current_score >= p_.keep_ratio * e.best_score;
    // Two modes that score alike (a corridor's mirror pose): the search cannot tell, and a
    // filter started on both picked the wrong one in 2 of 20 random buildings (6.6 and 7.5 m
    // off while mapping, its pose in the SLAM's term): nothing is seeded, the filter and the
    // robot's detections decide, and the final search flags the sensor ambiguous if it stays so.
    e.ambiguous = r.second.found && r.second.score >= p_.ambiguity_ratio * r.best.score;
    if (r.best.found && r.best.score >= p_.min_score && !keep && !e.ambiguous) {
      e.modes.push_back(r.best.pose);
      sharing.seedFromSearch(i, e.modes, p_.seed_sigma_xy, p_.seed_sigma_yaw);
      e.seeded = true;
      ++seeds_;
      ps.interval = p_.interval;  // look again soon: a grown map may move the best mode
    } else {
      ps.interval = std::min(2.0 * ps.interval, p_.max_interval);
    }
    ps.next = now + ps.interval;
    out.push_back(e);
  }
  seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace ispace_mapshare
