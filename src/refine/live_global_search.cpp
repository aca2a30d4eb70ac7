#include "ispace_mapshare/refine/live_global_search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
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

bool LiveGlobalSearcher::wanted(const MapSharing& sharing, size_t i) {
  const SensorStatus& st = sharing.status(i);
  return !st.config.has_initial_pose && st.robot_seeds == 0 && !st.finalized && !st.refined &&
         sharing.localMap(i);
}

LiveSearchJob LiveGlobalSearcher::plan(const MapSharing& sharing, double now,
                                       const std::function<GridMap()>& robot_map) {
  LiveSearchJob job;
  if (!p_.enabled || !std::isfinite(now) || !robot_map) return job;
  s_.resize(sharing.size());
  job.stamp = now;
  job.search = p_.search;
  bool have_map = false;
  for (size_t i = 0; i < sharing.size(); ++i) {
    const PerSensor& ps = s_[i];
    if (ps.planned || now < ps.next || !wanted(sharing, i)) continue;
    const auto lm = sharing.localMap(i);
    if (static_cast<int>(lm->staticCells().size()) < p_.min_static_cells) continue;
    if (!have_map) {  // the robot's map, once, when the first search is due
      job.map = robot_map();
      have_map = true;
      if (job.map.empty()) break;  // no map yet: nothing is due before the next call
      const GridMap& m = job.map;
      const double w = m.width * m.resolution, h = m.height * m.resolution;
      // The whole map, every yaw, pruned below what apply() needs: a best mode under min_score
      // seeds nothing, a second one under ambiguity_ratio of the best does not matter.
      job.window = {{m.origin_x + 0.5 * w, m.origin_y + 0.5 * h, 0.0},
                    0.5 * std::hypot(w, h) + m.resolution, kPi, p_.min_score, p_.ambiguity_ratio};
    }
    LiveSearchJob::Sensor js;
    js.index = i;
    js.points.reserve(lm->staticCells().size());
    for (const StaticCell& c : lm->staticCells()) js.points.push_back(c.centroid);
    job.sensors.push_back(std::move(js));
  }
  if (job.map.empty()) job.sensors.clear();
  for (const auto& js : job.sensors) {
    PerSensor& ps = s_[js.index];
    ps.planned = true;
    if (ps.interval <= 0.0) ps.interval = p_.interval;
  }
  return job;
}

LiveSearchOutcome LiveGlobalSearcher::run(const LiveSearchJob& job) {
  LiveSearchOutcome out;
  out.stamp = job.stamp;
  if (job.empty()) return out;
  const auto t0 = std::chrono::steady_clock::now();
  auto gsm = std::make_shared<const GlobalSearchMap>(job.map, job.search);
  for (const auto& js : job.sensors) {
    out.results.emplace_back(js.index, gsm->empty() ? GlobalSearchResult{}
                                                    : gsm->search(js.points, job.window));
    out.points.push_back(js.points);
  }
  out.map = std::move(gsm);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

std::vector<LiveSearchEvent> LiveGlobalSearcher::apply(MapSharing& sharing,
                                                       const LiveSearchOutcome& outcome) {
  std::vector<LiveSearchEvent> out;
  const auto t0 = std::chrono::steady_clock::now();
  s_.resize(sharing.size());
  // Read once, before any seed below: each sensor's entry as it was before its own seed.
  std::optional<Calibration> cal;
  for (size_t k = 0; k < outcome.results.size(); ++k) {
    const auto& [i, r] = outcome.results[k];
    if (i >= sharing.size()) continue;
    PerSensor& ps = s_[i];
    ps.planned = false;
    ++searches_;
    if (!wanted(sharing, i)) continue;  // placed by the robot's detections or settled meanwhile
    const SensorStatus& st = sharing.status(i);
    LiveSearchEvent e;
    e.sensor = i;
    e.stamp = outcome.stamp;
    if (!cal) cal = sharing.calibration();
    e.before = cal->sensors.at(i).pose;
    e.best_score = r.best.found ? r.best.score : 0.0;
    const bool placed = st.placed();
    e.current_score =
        placed && outcome.map ? outcome.map->score(outcome.points[k], e.before) : 0.0;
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
    ps.next = outcome.stamp + ps.interval;
    out.push_back(e);
  }
  seconds_ += outcome.seconds +
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

std::vector<LiveSearchEvent> LiveGlobalSearcher::update(MapSharing& sharing, double now,
                                                        const std::function<GridMap()>& robot_map) {
  const auto t0 = std::chrono::steady_clock::now();
  const LiveSearchJob job = plan(sharing, now, robot_map);
  seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (job.empty()) return {};
  return apply(sharing, run(job));
}

}  // namespace ispace_mapshare
