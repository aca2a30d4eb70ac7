#include "ispace_mapshare/refine/loop_closure.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <stdexcept>

#include "detail.h"
#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/parallel.h"
#include "ispace_mapshare/refine/global_search.h"
#include "ispace_mapshare/refine/joint_refinement.h"

namespace ispace_mapshare {

namespace {

using refine_detail::evenly;

/** Keyframe \a k's points within \a range, evenly up to \a n (n = 0: all). */
std::vector<Point2> pointsOf(const RefineKeyframe& k, double range, int n) {
  std::vector<Point2> in;
  for (const Point2& q : k.scan)
    if (std::isfinite(q.x) && std::isfinite(q.y) && std::hypot(q.x, q.y) <= range) in.push_back(q);
  if (n <= 0) return in;
  std::vector<Point2> out;
  for (size_t s : evenly(in.size(), n)) out.push_back(in[s]);
  return out;
}

/** The scans of keyframes i - w .. i + w placed in i's frame by the path: the points, hashed for
 * the ICP, and as an occupancy grid (1 where a point fell) for the search. */
struct Submap {
  std::vector<Point2> points;
  /** 0.1 m cells: the ICP's gates shrink to 0.05 m (0.3 m cells, one per widest gate, cost its
   * nearest-point searches twice the instructions: 164 M against 76 M on the paper scenario). */
  refine_detail::PointGrid index{0.1};
  GridMap grid;
};

GridMap rasterise(const std::vector<Point2>& pts, double resolution);

Submap submapOf(const std::vector<RefineKeyframe>& kfs, size_t i, const LoopSearchParams& p) {
  Submap m;
  std::vector<Point2>& pts = m.points;
  const size_t lo = i >= static_cast<size_t>(p.submap_keyframes) ? i - p.submap_keyframes : 0;
  const size_t hi = std::min(kfs.size() - 1, i + p.submap_keyframes);
  const Pose2 inv = kfs[i].pose.inverse();
  for (size_t k = lo; k <= hi; ++k) {
    const Pose2 t = inv.compose(kfs[k].pose);
    for (const Point2& q : pointsOf(kfs[k], p.max_range, 0)) pts.push_back(t.transform(q));
  }
  for (size_t k = 0; k < pts.size(); ++k) m.index.add(pts[k], static_cast<int>(k));
  m.index.build();
  m.grid = rasterise(pts, p.resolution);
  return m;
}

GridMap rasterise(const std::vector<Point2>& pts, double resolution) {
  GridMap m;
  m.resolution = resolution;
  if (pts.empty()) return m;
  double x0 = pts[0].x, x1 = x0, y0 = pts[0].y, y1 = y0;
  for (const Point2& q : pts) {
    x0 = std::min(x0, q.x), x1 = std::max(x1, q.x);
    y0 = std::min(y0, q.y), y1 = std::max(y1, q.y);
  }
  // A submap wider than this (its keyframes' poses hundreds of metres apart, which no laser's
  // submap spans: 0.4 km at 0.1 m cells) is left empty, not searched.
  constexpr double kMaxCells = 4096.0;
  const double w = std::ceil((x1 - x0 + 2.0) / resolution) + 1.0;
  const double h = std::ceil((y1 - y0 + 2.0) / resolution) + 1.0;
  if (!(w <= kMaxCells) || !(h <= kMaxCells)) return m;
  m.origin_x = x0 - 1.0, m.origin_y = y0 - 1.0;
  m.width = static_cast<int>(w);
  m.height = static_cast<int>(h);
  m.occupancy.assign(static_cast<size_t>(m.width) * m.height, 0.0f);
  for (const Point2& q : pts) {
    const int u = static_cast<int>(std::floor((q.x - m.origin_x) / resolution));
    const int v = static_cast<int>(std::floor((q.y - m.origin_y) / resolution));
    if (u >= 0 && v >= 0 && u < m.width && v < m.height)
      m.occupancy[static_cast<size_t>(v) * m.width + u] = 1.0f;
  }
  return m;
}

/** Point-to-point ICP of \a pts onto the submap's points from \a pose (closed-form rigid fits,
 * the gate shrinking to 5 cm): the search's lattice pose to the centimetre. A round that pairs
 * the same points as the round before at the same gate would give the same pose again (the fit
 * is closed-form): the rest of the rounds at that gate are skipped (the ICP was 0.077 of the
 * loop search's 0.145 CPU-s on the paper scenario). */
Pose2 icp(const Submap& m, const std::vector<Point2>& pts, Pose2 pose) {
  std::vector<int> paired, before;
  double gate_before = -1.0;
  bool settled = false;  // at gate_before
  for (double gate : {0.3, 0.2, 0.1, 0.1, 0.05, 0.05, 0.05, 0.05}) {
    if (settled && gate == gate_before) continue;
    std::vector<Point2> from, to;
    paired.clear();
    for (const Point2& q : pts) {
      const int k = m.index.nearest(pose.transform(q), gate);
      paired.push_back(k);
      if (k >= 0) from.push_back(q), to.push_back(m.points[k]);
    }
    if (from.size() < 10) return pose;
    settled = gate == gate_before && paired == before;
    if (settled) continue;
    pose = rigidFit(from, to);
    before.swap(paired);
    gate_before = gate;
  }
  return pose;
}

struct Candidate {
  size_t i, j;
};

/** Per searched keyframe j: up to `candidates` earlier keyframes within the window's reach, the
 * nearest of each pass (passes apart by min_index_gap). */
std::vector<Candidate> candidatesOf(const std::vector<Pose2>& path,
                                    const std::vector<double>& along, const LoopSearchParams& p) {
  std::vector<Candidate> out;
  const size_t gap = static_cast<size_t>(p.min_index_gap);
  for (size_t j = gap; j < path.size(); j += static_cast<size_t>(p.stride)) {
    std::vector<std::pair<double, size_t>> near;
    for (size_t i = 0; i + gap <= j; ++i) {
      const double reach =
          std::min(p.radius_max, p.radius_min + p.radius_per_m * (along[j] - along[i])) +
          p.overlap_distance;
      const double d = std::hypot(path[i].x - path[j].x, path[i].y - path[j].y);
      if (d <= reach) near.push_back({d, i});
    }
    std::sort(near.begin(), near.end());
    std::vector<size_t> chosen;
    for (const auto& [d, i] : near) {
      if (static_cast<int>(chosen.size()) >= p.candidates) break;
      if (std::any_of(chosen.begin(), chosen.end(),
                      [&](size_t c) { return (c > i ? c - i : i - c) < gap; }))
        continue;
      chosen.push_back(i);
      out.push_back({i, j});
    }
  }
  return out;
}

}  // namespace

std::string closureProblem(const std::vector<LoopClosure>& closures, size_t keyframes) {
  for (size_t c = 0; c < closures.size(); ++c) {
    const LoopClosure& l = closures[c];
    const std::string name = "closure " + std::to_string(c) + " (" + std::to_string(l.i) + " - " +
                             std::to_string(l.j) + ")";
    if (!(l.i < l.j && l.j < keyframes))
      return name + " is not of " + std::to_string(keyframes) + " keyframes (i < j < keyframes)";
    if (!l.relative.isFinite()) return name + "'s relative pose is not finite";
  }
  return "";
}

std::vector<Pose2> solveLoopGraph(const std::vector<RefineKeyframe>& kfs,
                                  std::vector<LoopClosure>& closures, const LoopSearchParams& p) {
  using Block = std::array<double, 3>;
  using Residual = refine_detail::RelativePoseResidual;
  const std::string problem = closureProblem(closures, kfs.size());
  if (!problem.empty()) throw std::invalid_argument("solveLoopGraph: " + problem);
  for (auto& c : closures) c.used = true;
  std::vector<Block> x;
  for (int round = 0; round < 5; ++round) {
    x.clear();
    for (const auto& k : kfs) x.push_back({k.pose.x, k.pose.y, k.pose.yaw});
    ceres::Problem problem;
    for (size_t k = 1; k < kfs.size(); ++k) {
      const Pose2 z = kfs[k - 1].pose.inverse().compose(kfs[k].pose);
      const double sxy = p.chain_sigma_xy + p.chain_sigma_xy_per_m * std::hypot(z.x, z.y);
      const double syaw = p.chain_sigma_yaw + p.chain_sigma_yaw_per_rad * std::abs(z.yaw);
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Residual, 3, 3, 3>(
                                   new Residual(z, 1.0 / sxy, 1.0 / syaw)),
                               nullptr, x[k - 1].data(), x[k].data());
    }
    std::vector<size_t> ids;  // the closures in this round's graph
    for (size_t c = 0; c < closures.size(); ++c) {
      if (!closures[c].used) continue;
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Residual, 3, 3, 3>(new Residual(
                                   closures[c].relative, 1.0 / p.sigma_xy, 1.0 / p.sigma_yaw)),
                               new ceres::CauchyLoss(1.0), x[closures[c].i].data(),
                               x[closures[c].j].data());
      ids.push_back(c);
    }
    if (ids.empty()) break;
    problem.SetParameterBlockConstant(x[0].data());
    const ceres::Solver::Options so = refine_detail::sparseOptions(100, p.threads);
    ceres::Solver::Summary sum;
    ceres::Solve(so, &problem, &sum);
    bool dropped = false;
    for (size_t c : ids) {
      double r[3];
      const Residual res(closures[c].relative, 1.0 / p.sigma_xy, 1.0 / p.sigma_yaw);
      res(x[closures[c].i].data(), x[closures[c].j].data(), r);
      if (std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) > p.max_outlier) {
        closures[c].used = false;
        dropped = true;
      }
    }
    if (!dropped) break;
  }
  std::vector<Pose2> out;
  if (std::none_of(closures.begin(), closures.end(), [](const LoopClosure& c) { return c.used; }))
    for (const auto& k : kfs) out.push_back(k.pose);
  else
    for (const auto& b : x) out.push_back({b[0], b[1], wrapAngle(b[2])});
  return out;
}

namespace {

/** LoopSearchParams::resolution, 0 resolved from the scans' reach. */
double searchResolution(const std::vector<RefineKeyframe>& kfs, const LoopSearchParams& p) {
  if (p.resolution > 0.0) return p.resolution;
  std::vector<double> r;
  for (size_t k = 0; k < kfs.size(); k += std::max<size_t>(1, kfs.size() / 50))
    for (const Point2& q : pointsOf(kfs[k], p.max_range, 100)) r.push_back(std::hypot(q.x, q.y));
  if (r.empty()) return 0.1;
  std::nth_element(r.begin(), r.begin() + static_cast<long>(0.9 * (r.size() - 1)), r.end());
  return std::clamp(r[static_cast<size_t>(0.9 * (r.size() - 1))] / 75.0, 0.1, 0.2);
}

}  // namespace

LoopSearchResult closeLoops(const std::vector<RefineKeyframe>& kfs,
                            const LoopSearchParams& params) {
  validateLoopSearchParams(params);
  const auto t0 = std::chrono::steady_clock::now();
  LoopSearchResult res;
  for (const auto& k : kfs) res.poses.push_back(k.pose);
  if (!params.enabled || kfs.size() < static_cast<size_t>(params.min_index_gap) + 1) return res;
  res.skipped = nonFiniteInput(kfs);
  if (!res.skipped.empty()) return res;
  LoopSearchParams p = params;
  p.resolution = searchResolution(kfs, params);
  // Each keyframe's matched points, once: a keyframe is searched against up to `candidates`
  // submaps and checks its neighbours' matches.
  std::vector<std::vector<Point2>> matched;
  for (const auto& k : kfs) matched.push_back(pointsOf(k, p.max_range, p.points));
  std::vector<double> along(kfs.size(), 0.0);
  for (size_t k = 1; k < kfs.size(); ++k)
    along[k] = along[k - 1] + std::hypot(kfs[k].pose.x - kfs[k - 1].pose.x,
                                         kfs[k].pose.y - kfs[k - 1].pose.y);
  GlobalSearchParams gp;
  gp.occupied = 0.5;
  gp.hit_sigma = p.resolution;
  gp.separation_xy = 1.0;
  gp.separation_yaw = deg2rad(10.0);
  std::mutex mu;
  // Each keyframe's reach: its farthest matched point.
  std::vector<double> reach(kfs.size(), 0.0);
  for (size_t k = 0; k < kfs.size(); ++k)
    for (const Point2& q : matched[k]) reach[k] = std::max(reach[k], std::hypot(q.x, q.y));
  // One search map per worker, rebuilt for each of its submaps in the same memory (new levels
  // for each had the kernel map and zero their pages: measured, 364k page faults on intel).
  std::vector<std::unique_ptr<GlobalSearchMap>> maps(static_cast<size_t>(std::max(1, p.threads)));
  std::set<std::pair<size_t, size_t>> matched_pairs;  // (i, j) of the closures
  // One search's candidates, in windows around where \a path puts them.
  const auto searchPass = [&](const std::vector<Candidate>& cands,
                               const std::vector<Pose2>& path) {
    // Grouped by i: one submap each, built when its group is searched and then freed.
    std::map<size_t, std::vector<size_t>> by_i;
    for (size_t c = 0; c < cands.size(); ++c) by_i[cands[c].i].push_back(c);
    std::vector<std::pair<size_t, std::vector<size_t>>> groups(by_i.begin(), by_i.end());
    parallelFor(groups.size(), p.threads, [&](size_t g, int worker) {
      const size_t i = groups[g].first;
      const Submap sub = submapOf(kfs, i, p);
      // The group's windows, and how far their points may fall off the submap's grid: stored as
      // zeros around it (measured, intel: half of the search's bounds had points off the grid).
      std::vector<std::pair<size_t, SearchWindow>> windows;
      double off = 0.0;  // (m)
      const GridMap& grid = sub.grid;
      for (size_t c : groups[g].second) {
        const size_t j = cands[c].j;
        if (static_cast<int>(matched[j].size()) < p.points / 3) continue;
        const double len = along[j] - along[i];
        SearchWindow w;
        w.center = path[i].inverse().compose(path[j]);
        w.radius_xy = std::min(p.radius_max, p.radius_min + p.radius_per_m * len);
        w.radius_yaw = std::min(p.yaw_max, p.yaw_min + p.yaw_per_m * len);
        w.min_score = p.min_score;  // a weaker best is rejected anyway: not searched for
        w.second_fraction = 1.0 - p.ambiguity;  // ... and so is a weaker second mode
        const double r = w.radius_xy + reach[j];
        off = std::max({off, grid.origin_x - (w.center.x - r), grid.origin_y - (w.center.y - r),
                        w.center.x + r - (grid.origin_x + grid.width * grid.resolution),
                        w.center.y + r - (grid.origin_y + grid.height * grid.resolution)});
        windows.push_back({j, w});
      }
      // (A path that is not finite gives no margin; nor more than a few times the submap.)
      const int margin =
          std::isfinite(off) ? static_cast<int>(std::min(std::ceil(off / grid.resolution) + 2.0,
                                                          4.0 * std::max(grid.width, grid.height)))
                             : 0;
      std::unique_ptr<GlobalSearchMap>& mine = maps[static_cast<size_t>(worker)];
      if (mine)
        mine->rebuild(grid, margin);
      else
        mine = std::make_unique<GlobalSearchMap>(grid, gp, margin);
      const GlobalSearchMap& map = *mine;
      if (map.empty()) return;
      for (const auto& [j, w] : windows) {
        const std::vector<Point2>& pts = matched[j];
        const GlobalSearchResult r = map.search(pts, w);
        if (!r.best.found || r.best.score < p.min_score || r.ambiguous(p.ambiguity)) continue;
        const double score = r.best.score;
        const Pose2 match = icp(sub, pts, r.best.pose);
        // j's neighbours at the same correction.
        double sum = 0.0;
        int n = 0;
        for (size_t k : {j - 1, j + 1}) {
          if (k >= kfs.size()) continue;  // j - 1 wraps round when j = 0
          const Pose2 rel = match.compose(kfs[j].pose.inverse().compose(kfs[k].pose));
          sum += map.score(matched[k], rel);
          ++n;
        }
        const double nb = n ? sum / n : 0.0;
        if (nb < p.min_score) continue;
        std::lock_guard<std::mutex> lock(mu);
        if (matched_pairs.insert({i, j}).second)  // (a pair searched again: its first match)
          res.closures.push_back({i, j, match, score, nb, false});
      }
    });
  };
  // Search after search: the candidates where the path puts them, then where the graph's
  // solution does, those not searched yet; while the graph moves the path (it closed a loop the
  // path missed) by more than the candidates' slack and the search finds matches. A path whose
  // drift is more than a window's reach off a revisit has that revisit among the candidates only
  // once the loops before it are closed (measured, freiburg-079 with fixed sensors, no guess,
  // seed 2: the SLAM's path 8.5 m off, refined 5.9 m off after one search, 0.11 m after three).
  std::vector<Pose2> path = res.poses;
  // Per j, each i searched with it and j's place in i's frame then (the window's centre). A
  // candidate is searched again unless an i within min_index_gap of it (the same pass by j's
  // place: its nearest keyframe shifts as the path moves) was searched with j within the
  // candidates' slack of where the path puts j now.
  std::vector<std::vector<std::pair<size_t, Point2>>> searched(kfs.size());
  const auto isNew = [&](const Candidate& c, const std::vector<Pose2>& at) {
    for (const auto& [i, centre] : searched[c.j]) {
      if ((i > c.i ? i - c.i : c.i - i) >= static_cast<size_t>(p.min_index_gap)) continue;
      const Pose2 now = at[i].inverse().compose(at[c.j]);
      if (std::hypot(now.x - centre.x, now.y - centre.y) <= p.overlap_distance) return false;
    }
    const Pose2 centre = at[c.i].inverse().compose(at[c.j]);
    searched[c.j].push_back({c.i, {centre.x, centre.y}});
    return true;
  };
  for (int n = 0; n < p.searches; ++n) {
    std::vector<Candidate> cands;
    for (const Candidate& c : candidatesOf(path, along, p))
      if (isNew(c, path)) cands.push_back(c);
    if (cands.empty()) break;
    res.searched += cands.size();
    const size_t before = res.closures.size();
    searchPass(cands, path);
    if (res.closures.size() == before && n > 0) break;
    // Same input, same graph: the threads found them in any order.
    std::sort(res.closures.begin(), res.closures.end(),
              [](const LoopClosure& a, const LoopClosure& b) {
                return a.j != b.j ? a.j < b.j : a.i < b.i;
              });
    if (res.closures.empty()) break;
    const std::vector<Pose2> searched_at = std::move(path);
    path = solveLoopGraph(kfs, res.closures, p);
    double moved = 0.0;  // (m) the most a keyframe moved from where this search placed it
    for (size_t k = 0; k < path.size(); ++k)
      moved = std::max(moved, std::hypot(path[k].x - searched_at[k].x,
                                         path[k].y - searched_at[k].y));
    res.used = res.missed = 0;
    for (LoopClosure& c : res.closures) {
      c.missed = false;
      if (!c.used) continue;
      ++res.used;
      const PoseError e = poseError(c.relative, kfs[c.i].pose.inverse().compose(kfs[c.j].pose));
      c.missed = e.xy >= p.missed_xy || e.yaw >= p.missed_yaw;
      res.missed += c.missed;
    }
    res.searches = n + 1;
    // No new candidates where the path moved less than the candidates' slack.
    if (!res.missed || !(moved > p.overlap_distance)) break;
  }
  if (res.missed) res.poses = path;  // (else the keyframes' poses, as given)
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace ispace_mapshare
