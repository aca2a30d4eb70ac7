#include "ispace_mapshare/slam/slam_engine.h"

#include <mrpt/config/CConfigFile.h>
#include <mrpt/maps/CMultiMetricMap.h>
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/maps/CSimplePointsMap.h>
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/obs/CActionRobotMovement2D.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CSensoryFrame.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPose3D.h>
#include <mrpt/random/RandomGenerators.h>
#include <mrpt/slam/CMetricMapBuilderRBPF.h>
#include <mrpt/system/string_utils.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <fstream>
#include <random>
#include <stdexcept>
#include <tuple>

#include "ispace_mapshare/core/names.h"
#include "ispace_mapshare/core/parallel.h"
#include "ispace_mapshare/core/point_grid.h"
#include "ispace_mapshare/slam/distance_field.h"
#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/slam/rbpf_resampling.h"
#include "ispace_mapshare/plugin/CDistributedSensorsMap.h"
#include "ispace_mapshare/plugin/CObservationDistributedSensors.h"

namespace ispace_mapshare {

using mrpt::slam::CMetricMapBuilderRBPF;

struct SlamEngine::Impl {
  std::unique_ptr<CMetricMapBuilderRBPF> rbpf;
  mrpt::obs::CActionRobotMovement2D::TMotionModelOptions motion;
  mrpt::bayes::CParticleFilter::TParticleFilterOptions pf;
  double keyframe_lin = 0.25, keyframe_ang = deg2rad(10.0);
  ProposalParams proposal;
  std::mt19937_64 rng;
  /** The last keyframes' scans (base_link, with normals): every particle matches the new scan
   * against them, placed by its own path (exact points: sub-cell, unlike its grid). */
  struct RefScan {
    size_t path_index;
    std::vector<SurfaceElement> elements;
  };
  std::deque<RefScan> refs;
  bool inserted = false;  ///< the improved proposal inserted a first scan
  /** The last scan's points, in its own base_link (ProposalParams::track_scans). */
  std::vector<Point2> previous_scan;
  size_t pathSize() const { return rbpf->mapPDF.m_particles.front().d->robotPath.size(); }
};

namespace {

/** With MRPT's own step (ImprovedProposal enabled = 0) the map PDF keeps a copy of every sensory
 * frame it inserted (its CSimpleMap, private; this package never reads it) and the copy shares
 * the observations. What they point to is released after the step: the points the grid's
 * likelihood cached in the scan (~13 kB a keyframe; MRPT 2.5 has no public reset of that cache,
 * hence the accessor) and the distributed-sensor observation's sensors (which would hold every
 * past version of the local maps alive) and points. The ranges' capacity stays (~10 kB). */
struct ScanPointsCache : mrpt::obs::CObservation2DRangeScan {
  static void release(mrpt::obs::CObservation2DRangeScan& o) {
    (o.*&ScanPointsCache::m_cachedMap).reset();
  }
};

void releaseStoredFrame(mrpt::obs::CObservation2DRangeScan& scan,
                        mrpt_plugin::CObservationDistributedSensors* sensors) {
  ScanPointsCache::release(scan);
  if (!sensors) return;
  std::vector<SharedSensor>().swap(sensors->sensors);
  std::vector<Point2>().swap(sensors->scan_in_base);
}

/** The scan as MRPT's observation, re-centred: MRPT spreads beams symmetrically over the
 * aperture around the sensor's x axis, so an asymmetric scan's centre goes into the sensor
 * pose. Returns beyond \a max_range are invalid. */
mrpt::obs::CObservation2DRangeScan::Ptr makeScanObservation(const LaserScan2D& scan,
                                                            const Pose2& laser_on_base,
                                                 double max_range) {
  auto obs = mrpt::obs::CObservation2DRangeScan::Create();
  const double centre = 0.5 * (scan.angle_min + scan.angle_max);
  const size_t n = scan.ranges.size();
  obs->aperture = static_cast<float>(std::fabs(scan.angle_increment) * (n - 1));
  obs->rightToLeft = scan.angle_increment > 0;
  obs->maxRange = static_cast<float>(std::min(scan.range_max, max_range));
  obs->sensorPose =
      mrpt::poses::CPose3D(laser_on_base.x, laser_on_base.y, 0.0, laser_on_base.yaw + centre, 0, 0);
  obs->timestamp = mrpt::Clock::fromDouble(scan.stamp);
  obs->sensorLabel = "LASER";
  obs->resizeScan(n);
  for (size_t i = 0; i < n; ++i) {
    const float r = scan.ranges[i];
    const bool ok = std::isfinite(r) && r >= scan.range_min && r <= obs->maxRange;
    obs->setScanRange(i, ok ? r : obs->maxRange);
    obs->setScanRangeValidity(i, ok);
  }
  return obs;
}

Pose2 toPose2(const mrpt::math::TPose3D& p) { return {p.x, p.y, p.yaw}; }

/** The sections the package owns take only their known keys: a typo is an error naming the key
 * and the closest known one (MRPT would read the default silently). */
void checkOwnSections(const mrpt::config::CConfigFileBase& ini, const std::string& file) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> owned = {
      {"ImprovedProposal",
       {"enabled", "step_xy", "step_yaw_deg", "refinements", "hessian_xy", "hessian_yaw_deg",
        "min_match_fraction", "reference_scans", "field_resolution", "tangent_reach",
        "max_tangent_reach", "match_sigma", "match_max_distance", "match_range", "stride",
        "edge_margin", "search_below", "search_xy", "search_xy_step", "search_yaw_deg",
        "search_yaw_step_deg", "search_stride", "track_scans", "track_min_std_xy",
        "track_min_std_yaw_deg", "track_below", "track_accept", "track_min_gain",
        "track_search_yaw_deg",
        "gauss_newton", "gauss_newton_iterations",
        "information_divisor", "threads"}},
      {"MotionModel", {"a1", "a2", "a3", "a4", "minStdXY", "minStdPHI_deg"}},
      {"JointRefinement",
       {"point_sigma", "sensor_point_sigma", "points_per_scan", "sensor_points_per_scan",
        "pair_distance", "sequential_pairs", "sequential_max_turn_deg", "max_pairs",
        "min_loop_index_gap", "min_pair_overlap", "solver_iterations", "joint_rounds", "localise_scans",
        "localise_prior_scale",
        "max_normal_angle_deg", "max_spread_increase", "threads",
        "unobservable_std_xy", "unobservable_std_yaw_deg", "free_log_odds", "conflict_clearance",
        "max_conflict_ratio", "restart_shift", "loop_search", "loop_min_score", "loop_radius_max",
        "loop_yaw_max_deg", "loop_stride", "loop_max_range", "loop_resolution",
        "loop_candidates", "odom_calibration", "odom_scale_std", "odom_drift_std_deg_per_m",
        "odom_rotation_scale_std", "odom_calibration_min_path", "odom_huber"}},
      {"MappingApplication_distributedSensorsMap_00_likelihoodOpts",
       {"slope_sigma_deg", "match_weight", "slope_miss_loglik", "decimation", "scale",
        "field_weight", "field_sigma"}}};
  for (const auto& [section, known] : owned) {
    if (!ini.sectionExists(section)) continue;
    std::vector<std::string> keys;
    ini.getAllKeys(section, keys);
    for (const auto& k : keys)
      if (std::find(known.begin(), known.end(), k) == known.end())
        throw std::invalid_argument("ini '" + file + "' [" + section + "] has the unknown key '" +
                                    k + "' (did you mean '" + closestName(k, known) + "'?)");
  }
}

/** [MotionModel]: MRPT's Gaussian odometry model (also the joint refinement's odometry noise). */
mrpt::obs::CActionRobotMovement2D::TMotionModelOptions readMotionModel(
    const mrpt::config::CConfigFileBase& ini) {
  mrpt::obs::CActionRobotMovement2D::TMotionModelOptions m;
  auto& g = m.gaussianModel;
  m.modelSelection = mrpt::obs::CActionRobotMovement2D::mmGaussian;
  g.a1 = ini.read_double("MotionModel", "a1", 0.05);
  g.a2 = ini.read_double("MotionModel", "a2", 0.001);
  g.a3 = ini.read_double("MotionModel", "a3", 0.05);
  g.a4 = ini.read_double("MotionModel", "a4", 0.05);
  g.minStdXY = ini.read_double("MotionModel", "minStdXY", 0.01);
  g.minStdPHI = deg2rad(ini.read_double("MotionModel", "minStdPHI_deg", 0.5));
  return m;
}

/** A yes/no key of the package's own sections: true / false, yes / no (any case) or an integer
 * (0 = false), as MRPT's read_bool reads them; anything else is an error naming the key. MRPT's
 * read_bool reads any other word as false without a word (checked on 2.5.8: "on" and "maybe"
 * are false, so "localise_scans = on" turned the step off). */
bool readBool(const mrpt::config::CConfigFileBase& ini, const std::string& sec,
              const std::string& key, bool def) {
  // MRPT keeps a "; comment" after the value (its read_bool and read_double skip it by reading
  // the leading number): cut it.
  std::string raw = ini.read_string(sec, key, "");
  raw = raw.substr(0, raw.find_first_of(";#"));
  const std::string v = mrpt::system::trim(raw);
  if (v.empty()) return def;
  std::string lower(v);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "true" || lower == "yes") return true;
  if (lower == "false" || lower == "no") return false;
  size_t used = 0;
  try {
    const long n = std::stol(v, &used);
    if (used == v.size()) return n != 0;
  } catch (const std::exception&) {
  }
  throw std::invalid_argument("[" + sec + "] " + key + " = " + v +
                              ": must be true, false, yes, no or an integer (0 = false)");
}

/** [sec] threads: 0 (one per core) to 256, else an error naming the key. */
int readThreads(const mrpt::config::CConfigFileBase& ini, const std::string& sec, int def) {
  const int t = ini.read_int(sec, "threads", def);
  if (t < 0 || t > 256)
    throw std::invalid_argument("[" + sec + "] threads = " + std::to_string(t) +
                                ": must be from 0 (one per core) to 256");
  return t;
}

/** [JointRefinement], with the odometry noise of [MotionModel]. */
JointRefineParams loadRefineParams(const mrpt::config::CConfigFileBase& ini,
                                   const mrpt::obs::CActionRobotMovement2D::TMotionModelOptions& m) {
  const std::string sec = "JointRefinement";
  JointRefineParams p;
  const auto& g = m.gaussianModel;
  p.odom_a1 = g.a1, p.odom_a2 = g.a2, p.odom_a3 = g.a3, p.odom_a4 = g.a4;
  p.odom_min_std_xy = g.minStdXY, p.odom_min_std_yaw = g.minStdPHI;
  p.point_sigma = ini.read_double(sec, "point_sigma", p.point_sigma);
  p.sensor_point_sigma = ini.read_double(sec, "sensor_point_sigma", p.sensor_point_sigma);
  p.points_per_scan = ini.read_int(sec, "points_per_scan", p.points_per_scan);
  p.sensor_points_per_scan = ini.read_int(sec, "sensor_points_per_scan", p.sensor_points_per_scan);
  p.pair_distance = ini.read_double(sec, "pair_distance", p.pair_distance);
  p.max_pairs = ini.read_int(sec, "max_pairs", p.max_pairs);
  p.sequential_pairs = ini.read_int(sec, "sequential_pairs", p.sequential_pairs);
  p.sequential_max_turn = deg2rad(
      ini.read_double(sec, "sequential_max_turn_deg", rad2deg(p.sequential_max_turn)));
  p.min_loop_index_gap = ini.read_int(sec, "min_loop_index_gap", p.min_loop_index_gap);
  p.min_pair_overlap = ini.read_double(sec, "min_pair_overlap", p.min_pair_overlap);
  p.solver_iterations = ini.read_int(sec, "solver_iterations", p.solver_iterations);
  p.joint_rounds = ini.read_int(sec, "joint_rounds", p.joint_rounds);
  p.localise_scans = readBool(ini, sec, "localise_scans", p.localise_scans);
  p.localise_prior_scale = ini.read_double(sec, "localise_prior_scale", p.localise_prior_scale);
  p.odom_calibration = readBool(ini, sec, "odom_calibration", p.odom_calibration);
  p.odom_scale_std = ini.read_double(sec, "odom_scale_std", p.odom_scale_std);
  p.odom_drift_std = deg2rad(
      ini.read_double(sec, "odom_drift_std_deg_per_m", rad2deg(p.odom_drift_std)));
  p.odom_rotation_scale_std =
      ini.read_double(sec, "odom_rotation_scale_std", p.odom_rotation_scale_std);
  p.odom_calibration_min_path =
      ini.read_double(sec, "odom_calibration_min_path", p.odom_calibration_min_path);
  p.odom_huber = ini.read_double(sec, "odom_huber", p.odom_huber);
  p.max_spread_increase = ini.read_double(sec, "max_spread_increase", p.max_spread_increase);
  p.max_normal_angle =
      deg2rad(ini.read_double(sec, "max_normal_angle_deg", rad2deg(p.max_normal_angle)));
  p.unobservable_std_xy = ini.read_double(sec, "unobservable_std_xy", p.unobservable_std_xy);
  p.free_log_odds = ini.read_double(sec, "free_log_odds", p.free_log_odds);
  p.conflict_clearance = ini.read_double(sec, "conflict_clearance", p.conflict_clearance);
  p.max_conflict_ratio = ini.read_double(sec, "max_conflict_ratio", p.max_conflict_ratio);
  p.restart_shift = ini.read_double(sec, "restart_shift", p.restart_shift);
  p.unobservable_std_yaw =
      deg2rad(ini.read_double(sec, "unobservable_std_yaw_deg", rad2deg(p.unobservable_std_yaw)));
  LoopSearchParams& l = p.loop;
  l.enabled = readBool(ini, sec, "loop_search", l.enabled);
  l.min_score = ini.read_double(sec, "loop_min_score", l.min_score);
  l.radius_max = ini.read_double(sec, "loop_radius_max", l.radius_max);
  l.yaw_max = deg2rad(ini.read_double(sec, "loop_yaw_max_deg", rad2deg(l.yaw_max)));
  l.stride = ini.read_int(sec, "loop_stride", l.stride);
  l.max_range = ini.read_double(sec, "loop_max_range", l.max_range);
  l.resolution = ini.read_double(sec, "loop_resolution", l.resolution);
  l.candidates = ini.read_int(sec, "loop_candidates", l.candidates);
  l.searches = ini.read_int(sec, "loop_searches", l.searches);
  l.min_index_gap = p.min_loop_index_gap;
  const int threads = readThreads(ini, sec, 0);
  p.threads = threads > 0 ? threads : hardwareThreads();
  l.threads = p.threads;
  validateLoopSearchParams(l);
  if (!(p.point_sigma > 0) || p.points_per_scan < 1 || p.sensor_points_per_scan < 1 ||
      p.solver_iterations < 1 || p.max_pairs < 0 || p.sequential_pairs < 1 ||
      !(p.sequential_max_turn >= 0) || p.joint_rounds < 0 ||
      !(p.localise_prior_scale > 0) || !std::isfinite(p.localise_prior_scale) ||
      !(p.odom_scale_std >= 0) || !(p.odom_drift_std >= 0) || !(p.odom_rotation_scale_std >= 0) ||
      !(p.odom_huber >= 0) || !std::isfinite(p.odom_huber) ||
      !(p.conflict_clearance >= 0 && p.conflict_clearance < 10) ||
      !(p.restart_shift >= 0 && p.restart_shift <= 5))
    throw std::invalid_argument(
        "[JointRefinement]: point_sigma must be > 0, points_per_scan, sensor_points_per_scan, "
        "solver_iterations and sequential_pairs >= 1, sequential_max_turn_deg, max_pairs and "
        "joint_rounds >= 0, localise_prior_scale finite and > 0, the odom_*_std >= 0, "
        "odom_huber finite and >= 0, conflict_clearance in [0, 10) m, restart_shift in "
        "[0, 5] m");
  return p;
}

ProposalParams loadProposalParams(const mrpt::config::CConfigFileBase& ini) {
  const std::string sec = "ImprovedProposal";
  ProposalParams p;
  p.enabled = readBool(ini, sec, "enabled", false);
  p.step_xy = ini.read_double(sec, "step_xy", p.step_xy);
  p.step_yaw = deg2rad(ini.read_double(sec, "step_yaw_deg", rad2deg(p.step_yaw)));
  p.refinements = ini.read_int(sec, "refinements", p.refinements);
  p.hessian_xy = ini.read_double(sec, "hessian_xy", p.hessian_xy);
  p.hessian_yaw = deg2rad(ini.read_double(sec, "hessian_yaw_deg", rad2deg(p.hessian_yaw)));
  p.min_match_fraction = ini.read_double(sec, "min_match_fraction", p.min_match_fraction);
  p.reference_scans = ini.read_int(sec, "reference_scans", p.reference_scans);
  p.field_resolution = ini.read_double(sec, "field_resolution", p.field_resolution);
  p.tangent_reach = ini.read_double(sec, "tangent_reach", p.tangent_reach);
  p.max_tangent_reach = ini.read_double(sec, "max_tangent_reach", p.max_tangent_reach);
  p.match_sigma = ini.read_double(sec, "match_sigma", p.match_sigma);
  p.match_max_distance = ini.read_double(sec, "match_max_distance", p.match_max_distance);
  p.match_range = ini.read_double(sec, "match_range", p.match_range);
  p.stride = ini.read_int(sec, "stride", p.stride);
  p.edge_margin = ini.read_double(sec, "edge_margin", p.edge_margin);
  p.search_below = ini.read_double(sec, "search_below", p.search_below);
  p.search_xy = ini.read_double(sec, "search_xy", p.search_xy);
  p.search_xy_step = ini.read_double(sec, "search_xy_step", p.search_xy_step);
  p.search_yaw = deg2rad(ini.read_double(sec, "search_yaw_deg", rad2deg(p.search_yaw)));
  p.search_yaw_step =
      deg2rad(ini.read_double(sec, "search_yaw_step_deg", rad2deg(p.search_yaw_step)));
  p.search_stride = ini.read_int(sec, "search_stride", p.search_stride);
  p.track_scans = readBool(ini, sec, "track_scans", p.track_scans);
  p.track_min_std_xy = ini.read_double(sec, "track_min_std_xy", p.track_min_std_xy);
  p.track_min_std_yaw =
      deg2rad(ini.read_double(sec, "track_min_std_yaw_deg", rad2deg(p.track_min_std_yaw)));
  p.track_below = ini.read_double(sec, "track_below", p.track_below);
  p.track_accept = ini.read_double(sec, "track_accept", p.track_accept);
  p.track_min_gain = ini.read_double(sec, "track_min_gain", p.track_min_gain);
  p.track_search_yaw =
      deg2rad(ini.read_double(sec, "track_search_yaw_deg", rad2deg(p.track_search_yaw)));
  p.gauss_newton = readBool(ini, sec, "gauss_newton", p.gauss_newton);
  p.gauss_newton_iterations = ini.read_int(sec, "gauss_newton_iterations", p.gauss_newton_iterations);
  p.information_divisor = ini.read_double(sec, "information_divisor", p.information_divisor);
  p.threads = readThreads(ini, sec, p.threads);
  if (!(p.step_xy > 0) || !(p.step_yaw > 0) || p.refinements < 0 || !(p.hessian_xy > 0) ||
      !(p.hessian_yaw > 0) || p.min_match_fraction < 0 || p.min_match_fraction > 1 ||
      p.reference_scans < 1 || !(p.field_resolution > 0) || !(p.tangent_reach >= 0) ||
      p.max_tangent_reach < p.tangent_reach ||
      !(p.match_sigma > 0) || !(p.match_max_distance > 0) || !(p.match_range > 0) || p.stride < 1 ||
      !(p.edge_margin >= 0) || p.gauss_newton_iterations < 0 || !(p.information_divisor > 0) ||
      !(p.search_below >= 0 && p.search_below <= 1) || !(p.search_xy >= 0 && p.search_xy <= 5) ||
      !(p.search_yaw >= 0 && p.search_yaw <= kPi) || !(p.search_xy_step > 0) ||
      !(p.search_yaw_step > 0) || p.search_stride < 1 || !(p.track_min_std_xy >= 0) ||
      !(p.track_min_std_yaw >= 0) || !(p.track_below >= 0 && p.track_below <= 1) ||
      !(p.track_min_gain >= 0 && p.track_min_gain <= 1) ||
      !(p.track_accept >= 0 && p.track_accept <= 1) ||
      !(p.track_search_yaw >= 0 && p.track_search_yaw <= kPi))
    throw std::invalid_argument(
        "[ImprovedProposal]: steps, field_resolution, match_sigma, match_max_distance, "
        "match_range and information_divisor must be > 0, refinements, edge_margin and "
        "gauss_newton_iterations >= 0, reference_scans and stride >= 1, max_tangent_reach >= "
        "tangent_reach >= 0, min_match_fraction and search_below in [0, 1], search_xy in [0, 5] m, "
        "search_yaw_deg in [0, 180], the search steps > 0, search_stride >= 1, the track_min_std_* "
        ">= 0, track_below, track_accept and track_min_gain in [0, 1], track_search_yaw_deg in "
        "[0, 180]");
  return p;
}

/** The reference scans placed by one particle's path, in the map frame. */
void placeReferences(const std::deque<SlamEngine::RefScanView>& refs,
                     const std::deque<mrpt::math::TPose3D>& path,
                     std::vector<SurfaceElement>& out) {
  out.clear();
  for (const auto& r : refs) {
    appendTransformed(toPose2(path[r.path_index]), *r.elements, out);
  }
}
GridMap toGridMap(const mrpt::maps::COccupancyGridMap2D& grid) {
  GridMap out;
  out.resolution = grid.getResolution();
  out.origin_x = grid.getXMin();
  out.origin_y = grid.getYMin();
  out.width = static_cast<int>(grid.getSizeX());
  out.height = static_cast<int>(grid.getSizeY());
  out.occupancy.resize(static_cast<size_t>(out.width) * out.height);
  for (int j = 0; j < out.height; ++j)
    for (int i = 0; i < out.width; ++i) {
      const float pr = 1.0f - grid.getCell(i, j);  // MRPT stores p(free)
      out.occupancy[static_cast<size_t>(j) * out.width + i] =
          std::fabs(pr - 0.5f) < 1e-3f ? -1.0f : pr;
    }
  return out;
}

}  // namespace

namespace {
/** Half the side of the field a scan is matched in: the scan's reach, capped by match_range. */
double fieldReach(const std::vector<Point2>& scan, const ProposalParams& pp) {
  double reach = 0.5;
  for (const Point2& q : scan) reach = std::max(reach, std::hypot(q.x, q.y) + 0.5);
  return std::min(reach, pp.match_range + 0.5);
}

/** The field over +-\a window around \a centre, its hit model's random term over \a reach. */
DistanceField proposalField(const Point2& centre, double window, double reach,
                            const std::vector<SurfaceElement>& refs, const ProposalParams& pp) {
  LikelihoodFieldParams lp;
  lp.sigma = pp.match_sigma;
  lp.max_distance = pp.match_max_distance;
  lp.max_range = reach;
  return DistanceField::fromElements(pp.field_resolution, centre, window, refs, lp);
}

/** The fraction of \a pts (every \a stride-th) at \a at with one of \a ref within \a radius:
 * the check of every scan, without a distance field. */
double pointsMatched(const std::vector<Point2>& ref, const std::vector<Point2>& pts,
                     const Pose2& at, double radius, int stride) {
  PointGrid grid(radius);
  for (size_t k = 0; k < ref.size(); ++k) grid.add(ref[k], static_cast<int>(k));
  grid.build();
  size_t hits = 0, n = 0;
  for (size_t k = 0; k < pts.size(); k += static_cast<size_t>(stride), ++n)
    hits += grid.nearest(at.transform(pts[k]), radius) >= 0;
  return n ? static_cast<double>(hits) / static_cast<double>(n) : 0.0;
}
}  // namespace

SlamEngine::Proposal SlamEngine::fitOnField(const DistanceField& field, const Pose2& pred,
                                            const Eigen::Matrix3d& cov,
                                            const std::vector<Point2>& scan,
                                            const ProposalParams* params) const {
  const ProposalParams& pp = params ? *params : impl_->proposal;
  const auto loglik = [&](const Pose2& x) { return field.logLikelihood(scan, x, pp.stride); };
  const GaussNewtonTerms gn = [&](const Pose2& x, Eigen::Matrix3d& H, Eigen::Vector3d& grad) {
    field.gaussNewton(scan, x, pp.stride, 3.0 * pp.match_sigma, pp.match_sigma, H, grad);
  };
  // The odometry may be off beyond the climb's reach: then a window search (ProposalParams).
  const auto matched = [&](const Pose2& x) {
    return field.matchedFraction(scan, x, 2.0 * pp.field_resolution);
  };
  const auto coarse = [&](const Pose2& x) {
    return field.logLikelihood(scan, x, pp.search_stride);
  };
  const ProposalGaussian g = fitProposalSearching(loglik, coarse, matched, pred, cov, pp,
                                                  pp.gauss_newton ? gn : GaussNewtonTerms{});
  const double fraction = matched(g.mean);
  if (fraction >= pp.min_match_fraction) return {g.mean, g.covariance, true, fraction};
  return {pred, cov, false, fraction};  // nothing to match: the motion model alone
}

SlamEngine::Proposal SlamEngine::proposeParticle(const Pose2& pred, const Eigen::Matrix3d& cov,
                                                 const std::vector<Point2>& scan,
                                                 const std::vector<SurfaceElement>& refs) const {
  const double reach = fieldReach(scan, impl_->proposal);
  const DistanceField field =
      proposalField({pred.x, pred.y}, reach, reach, refs, impl_->proposal);
  return fitOnField(field, pred, cov, scan);
}

std::vector<Point2> SlamEngine::matchPoints(const std::vector<Point2>& scan_in_base) const {
  // Not the farthest points, which the reference scans (taken behind) do not cover yet and
  // which would pull every particle back along a corridor.
  double far = 0.0;
  for (const Point2& q : scan_in_base) far = std::max(far, std::hypot(q.x, q.y));
  const double limit = std::min(impl_->proposal.match_range, far - impl_->proposal.edge_margin);
  std::vector<Point2> out;
  for (const Point2& q : scan_in_base)
    if (std::hypot(q.x, q.y) <= limit) out.push_back(q);
  return out;
}

Eigen::Matrix3d SlamEngine::motionCovariance(const Pose2& delta) const {
  mrpt::obs::CActionRobotMovement2D act;
  act.computeFromOdometry(mrpt::poses::CPose2D(delta.x, delta.y, delta.yaw), impl_->motion);
  const auto c = std::get<0>(act.poseChange->getCovarianceAndMean());
  Eigen::Matrix3d out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = c(i, j);
  return out;
}

Pose2 SlamEngine::trackScan(const std::vector<Point2>& scan_in_base, const Pose2& pred,
                            const Pose2& step) {
  const ProposalParams& pp = impl_->proposal;
  // Against the previous scan alone, not the particles' references (nor the last step's scan):
  // where a filter's map is off (stretched along a corridor) the wheels do not fit it either,
  // and a correction towards it feeds the error back; a scan 0.25 m ahead sees new ground that
  // a look-alike pose explains (measured on simulated buildings with exact wheels: 0.2-0.4 m
  // jumps along corridors, RBPF ATE 0.10 -> 0.21 and 0.42 m). Two consecutive scans tell a slip.
  const std::vector<Point2> previous = std::move(impl_->previous_scan);
  impl_->previous_scan = scan_in_base;
  // A scan that makes a step is matched by every particle (from this prediction): not here.
  // Measured with it: the logs whose every scan is a step (1 m apart) worse (edmonton relations
  // 0.38 -> 1.03 m, aces 0.66 -> 2.10).
  const Pose2 from_step = kf_odom_.back().inverse().compose(pred);
  if (std::hypot(from_step.x, from_step.y) > impl_->keyframe_lin ||
      std::fabs(from_step.yaw) > impl_->keyframe_ang)
    return pred;
  const std::vector<Point2> pts = matchPoints(scan_in_base);
  if (previous.empty() || pts.empty()) return pred;
  // In the previous scan's frame: the wheels put this one at `step`. Checked on its points
  // first (cheap); its surface's field only where they disagree (a field a scan cost 1.11x wall
  // on a simulated building at 20 Hz; 6 of its 2660 scans need one).
  const double radius = 2.0 * pp.field_resolution;
  ++tracked_scans_;
  if (pointsMatched(previous, pts, step, radius, 2 * pp.stride) >= pp.track_below) return pred;
  const double reach = fieldReach(pts, pp);
  const DistanceField field = proposalField(
      {0.0, 0.0}, reach + std::hypot(step.x, step.y), reach,
      scanElements(previous, pp.stride, pp.tangent_reach, pp.max_tangent_reach), pp);
  const double at_wheels = field.matchedFraction(pts, step, radius);
  if (at_wheels >= pp.track_below) return pred;  // the wheels agree with the scans
  const Eigen::Matrix3d cov =
      addStdFloors(motionCovariance(step), pp.track_min_std_xy, pp.track_min_std_yaw);
  ProposalParams wide = pp;  // the window search over the tracking's yaw range
  wide.search_yaw = pp.track_search_yaw;
  const Proposal m = fitOnField(field, step, cov, pts, &wide);
  // New ground, or a person in front, matches little anywhere: corrected only where the scan
  // matches the previous one well and clearly better than at the wheels' step (of the points
  // the wheels' step leaves unmatched, at most 1 - track_min_gain left).
  const double unmatched = 1.0 - m.fraction;
  if (!m.matched || unmatched > 1.0 - pp.track_accept ||
      unmatched > (1.0 - pp.track_min_gain) * (1.0 - at_wheels))
    return pred;
  ++tracked_matched_;
  return pred.compose(step.inverse().compose(m.mean));
}

bool SlamEngine::improvedStep(mrpt::obs::CSensoryFrame& sf, const std::vector<Point2>& scan_in_base,
                              const Pose2& odom) {
  auto& pdf = impl_->rbpf->mapPDF;
  const bool first = !impl_->inserted;
  const Pose2 delta = kf_odom_.back().inverse().compose(odom);
  if (!first && std::hypot(delta.x, delta.y) <= impl_->keyframe_lin &&
      std::fabs(delta.yaw) <= impl_->keyframe_ang)
    return false;
  const Eigen::Matrix3d local_cov = motionCovariance(delta);
  std::deque<RefScanView> refs;
  for (const auto& r : impl_->refs) refs.push_back({r.path_index, &r.elements});
  const std::vector<Point2> match_pts = matchPoints(scan_in_base);
  // The matches, in parallel (each particle against its own references, nothing shared but
  // read-only inputs); then the draws in particle order on this thread, the weights and the
  // maps' insertions in parallel again.
  const size_t n = pdf.m_particles.size();
  const int threads = impl_->proposal.threads > 0 ? impl_->proposal.threads : hardwareThreads();
  std::vector<Proposal> proposals(n);
  if (!first) {
    // Copies of one particle (the resampling's) have the same poses where their references and
    // prediction come from, so the same proposal: it is fitted once (the draws still differ).
    const auto same_inputs = [&](size_t i, size_t j) {
      const auto& a = pdf.m_particles[i].d->robotPath;
      const auto& b = pdf.m_particles[j].d->robotPath;
      if (!(a.back() == b.back())) return false;
      for (const auto& r : refs)
        if (!(a[r.path_index] == b[r.path_index])) return false;
      return true;
    };
    std::vector<size_t> source(n), fitted;
    for (size_t i = 0; i < n; ++i) {
      source[i] = i;
      for (size_t j : fitted)
        if (same_inputs(i, j)) {
          source[i] = j;
          break;
        }
      if (source[i] == i) fitted.push_back(i);
    }
    std::vector<std::vector<SurfaceElement>> ref_elements(static_cast<size_t>(threads));
    parallelFor(fitted.size(), threads, [&](size_t k, int worker) {
      const size_t i = fitted[k];
      const auto& d = *pdf.m_particles[i].d;
      const Pose2 prev = toPose2(d.robotPath.back());
      placeReferences(refs, d.robotPath, ref_elements[worker]);
      proposals[i] = proposeParticle(prev.compose(delta), rotateCovariance(local_cov, prev.yaw),
                                     match_pts, ref_elements[worker]);
    });
    for (size_t i = 0; i < n; ++i) proposals[i] = proposals[source[i]];
    proposals_fitted_ += fitted.size();
    proposals_needed_ += n;
  }
  // The draws in particle order (one generator), then each particle's weight and map on the
  // threads: its own maps, the frame read only. The first particle's weight is taken here first:
  // it builds the points that the frame's scan caches for the grid's likelihood field (MRPT
  // builds them on first use, unguarded), which the others then only read.
  for (size_t i = 0; i < n; ++i) {
    auto& d = *pdf.m_particles[i].d;
    Pose2 next = toPose2(d.robotPath.back());
    if (!first) next = samplePose(proposals[i].mean, proposals[i].covariance, impl_->rng);
    d.robotPath.push_back(mrpt::math::TPose3D(next.x, next.y, 0.0, next.yaw, 0.0, 0.0));
  }
  if (!first) {
    // The weight as MRPT's standard proposal gives it: the multi-map likelihood (grid + the
    // distributed-sensor term) at the drawn pose.
    const auto weigh = [&](size_t i, int) {
      auto& part = pdf.m_particles[i];
      const mrpt::poses::CPose3D q(part.d->robotPath.back());
      double ll = 0.0;
      for (const auto& o : sf) ll += part.d->mapTillNow.computeObservationLikelihood(*o, q);
      part.log_w += impl_->pf.powFactor * ll;
    };
    if (n > 0) weigh(0, 0);
    parallelFor(n > 0 ? n - 1 : 0, threads, [&](size_t i, int w) { weigh(i + 1, w); });
  }
  pdf.normalizeWeights();
  if (pdf.ESS() < impl_->pf.BETA) resampleParticles(pdf, impl_->pf, threads);
  // Into every particle's maps, as CMultiMetricMapPDF::insertObservation does, without the copy
  // of the frame that it keeps in its CSimpleMap (never read here): memory follows the map, not
  // the distance driven (bench/soak.md).
  parallelFor(n, threads, [&](size_t i, int) {
    auto& part = pdf.m_particles[i];
    sf.insertObservationsInto(part.d->mapTillNow, mrpt::poses::CPose3D(part.d->robotPath.back()));
  });
  impl_->inserted = true;
  // This scan is a reference for the next ones.
  Impl::RefScan r;
  r.path_index = impl_->pathSize() - 1;
  r.elements = scanElements(scan_in_base, impl_->proposal.stride, impl_->proposal.tangent_reach,
                            impl_->proposal.max_tangent_reach);
  impl_->refs.push_back(std::move(r));
  while (static_cast<int>(impl_->refs.size()) > impl_->proposal.reference_scans)
    impl_->refs.pop_front();
  return true;
}

JointRefineParams loadJointRefineParams(const std::string& ini_file) {
  if (ini_file.empty() || !std::ifstream(ini_file).good())
    throw std::invalid_argument("ini file '" + ini_file + "' does not exist");
  mrpt::config::CConfigFile ini(ini_file);
  checkOwnSections(ini, ini_file);
  return loadRefineParams(ini, readMotionModel(ini));
}

SlamEngine::SlamEngine(const SlamEngineParams& p) : impl_(new Impl), p_(p) {
  ispace_mapshare_mrpt_plugin_register_classes();
  checkRequestedMapTypes(p_.ini_file);  // throws MapTypeError naming the unregistered type
  for (const auto& name : requestedMapTypes(p_.ini_file))
    has_plugin_map_ = has_plugin_map_ || name == "distributedSensorsMap" ||
                      name == "ispace_mapshare::mrpt_plugin::CDistributedSensorsMap";

  mrpt::config::CConfigFile ini(p_.ini_file);
  checkOwnSections(ini, p_.ini_file);
  CMetricMapBuilderRBPF::TConstructionOptions opts;
  opts.loadFromConfigFile(ini, "MappingApplication");
  if (p_.particles > 0) opts.PF_options.sampleSize = static_cast<unsigned int>(p_.particles);
  if (opts.PF_options.sampleSize < 1 || opts.PF_options.sampleSize > 10000)
    throw std::invalid_argument("ini '" + p_.ini_file + "' [MappingApplication] sampleSize = '" +
                                ini.read_string("MappingApplication", "sampleSize", "") +
                                "': must be a whole number from 1 to 10000");
  for (auto& def : opts.mapsInitializers) {
    if (auto* d = dynamic_cast<mrpt_plugin::CDistributedSensorsMap::TMapDefinition*>(def.get()))
      d->likelihoodOpts.scale *= p_.term_scale;
  }
  impl_->motion = readMotionModel(ini);

  impl_->pf = opts.PF_options;
  impl_->keyframe_lin = std::min(opts.insertionLinDistance, opts.localizeLinDistance);
  impl_->keyframe_ang = std::min(opts.insertionAngDistance, opts.localizeAngDistance);
  impl_->proposal = loadProposalParams(ini);
  refine_ = loadRefineParams(ini, impl_->motion);
  impl_->rng.seed(p_.seed * 2654435761ULL + 17);
  mrpt::random::getRandomGenerator().randomize(static_cast<uint32_t>(p_.seed));
  impl_->rbpf = std::make_unique<CMetricMapBuilderRBPF>(opts);
  impl_->rbpf->setVerbosityLevel(mrpt::system::LVL_ERROR);
  impl_->rbpf->initialize();
}

SlamEngine::~SlamEngine() = default;

bool SlamEngine::processScan(const LaserScan2D& scan, const Pose2& odom, const Pose2& laser_on_base,
                             const std::vector<SharedSensor>& sensors) {
  using namespace mrpt::obs;
  if (validateScan(scan) != ScanError::kOk) return false;
  if (!odom.isFinite() || !laser_on_base.isFinite()) return false;
  const Pose2 delta = have_odom_ ? raw_odom_.inverse().compose(odom) : Pose2{};
  // The odometry the filter runs on: the wheels' chain, corrected where the scans say the wheels
  // slipped (ProposalParams::track_scans).
  Pose2 tracked = have_odom_ ? last_odom_.compose(delta) : odom;
  if (!have_odom_) kf_odom_.push_back(odom);  // path[0] is the start pose
  have_odom_ = true;
  raw_odom_ = odom;

  CActionCollection acts;
  CActionRobotMovement2D act;
  act.computeFromOdometry(mrpt::poses::CPose2D(delta.x, delta.y, delta.yaw), impl_->motion);
  act.timestamp = mrpt::Clock::fromDouble(scan.stamp);
  acts.insert(act);

  auto obs = makeScanObservation(scan, laser_on_base, p_.robot_max_range);
  obs->timestamp = act.timestamp;
  CSensoryFrame sf;
  sf.insert(obs);
  const bool term = has_plugin_map_ && p_.distributed_sensor_term && !sensors.empty();
  std::vector<Point2> pts;  // the scan in base_link, for the term and the proposal alike
  if (term || impl_->proposal.enabled) pts = scanToPoints(scan, laser_on_base, p_.robot_max_range);
  if (impl_->proposal.enabled && impl_->proposal.track_scans)
    tracked = trackScan(pts, tracked, delta);
  last_odom_ = tracked;
  mrpt_plugin::CObservationDistributedSensors::Ptr d;
  if (term) {
    d = mrpt_plugin::CObservationDistributedSensors::Create();
    d->timestamp = act.timestamp;
    d->sensorLabel = "DISTRIBUTED_SENSORS";
    d->sensorPose = obs->sensorPose;
    d->sensors = sensors;
    d->scan_in_base = pts;
    sf.insert(d);
  }
  const size_t before = impl_->pathSize();
  if (impl_->proposal.enabled) {
    improvedStep(sf, pts, tracked);  // keeps no copy of the frame
  } else {
    impl_->rbpf->processActionObservation(acts, sf);
    releaseStoredFrame(*obs, d.get());  // MRPT's map PDF keeps the frame
  }
  const size_t after = impl_->pathSize();
  const bool ran = after > before;
  if (ran) {
    for (size_t k = before; k < after; ++k) kf_odom_.push_back(tracked);
    ++keyframes_;
  }
  if (!scans_.empty() && !(scan.stamp > scans_.back().stamp)) scans_sorted_ = false;
  scans_.push_back({scan.stamp, tracked, static_cast<int>(after) - 1});
  return ran;
}

size_t SlamEngine::bestParticle() const {
  const auto& parts = impl_->rbpf->mapPDF.m_particles;
  size_t best = 0;
  for (size_t i = 1; i < parts.size(); ++i)
    if (parts[i].log_w > parts[best].log_w) best = i;
  return best;
}

Pose2 SlamEngine::currentPose() const {
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  const Pose2 kf = toPose2(path.back());
  if (!have_odom_) return kf;
  return kf.compose(kf_odom_.back().inverse().compose(last_odom_));
}

Pose2 SlamEngine::mapToOdom() const {
  return have_odom_ ? currentPose().compose(raw_odom_.inverse()) : Pose2{};
}

std::vector<Pose2> SlamEngine::particlePoses() const {
  std::vector<Pose2> out;
  const Pose2 rel = have_odom_ ? kf_odom_.back().inverse().compose(last_odom_) : Pose2{};
  for (const auto& pt : impl_->rbpf->mapPDF.m_particles)
    out.push_back(toPose2(pt.d->robotPath.back()).compose(rel));
  return out;
}

Eigen::Matrix3d SlamEngine::poseCovariance() const {
  const auto& parts = impl_->rbpf->mapPDF.m_particles;
  double mx = std::numeric_limits<double>::lowest();
  for (const auto& pt : parts) mx = std::max(mx, pt.log_w);
  std::vector<double> w(parts.size());
  for (size_t i = 0; i < parts.size(); ++i) w[i] = std::exp(parts[i].log_w - mx);
  Eigen::Matrix3d C;
  weightedPoseMean(particlePoses(), w, &C);
  return C;
}

GridMap SlamEngine::map() const {
  const auto* mm = impl_->rbpf->getCurrentlyBuiltMetricMap();
  if (!mm) return {};
  const auto grid = mm->mapByClass<mrpt::maps::COccupancyGridMap2D>();
  if (!grid) return {};
  return toGridMap(*grid);
}

GridMap SlamEngine::renderMap(const std::vector<RenderScan>& scans) const {
  const auto* mm = impl_->rbpf->getCurrentlyBuiltMetricMap();
  const auto best = mm ? mm->mapByClass<mrpt::maps::COccupancyGridMap2D>() : nullptr;
  if (!best) return {};
  mrpt::maps::COccupancyGridMap2D grid(-10, 10, -10, 10, best->getResolution());
  grid.insertionOptions = best->insertionOptions;
  for (const RenderScan& r : scans) {
    if (!r.scan) continue;
    const auto obs = makeScanObservation(*r.scan, r.laser_on_base, p_.robot_max_range);
    const mrpt::poses::CPose3D pose(r.pose.x, r.pose.y, 0.0, r.pose.yaw, 0, 0);
    grid.insertObservation(*obs, pose);
  }
  return toGridMap(grid);
}


namespace {
/** The pose of the scan \a r along \a path: its step's pose moved by the odometry since. */
bool poseOnPath(const ScanRecord& r, const std::deque<mrpt::math::TPose3D>& path,
                const std::vector<Pose2>& kf_odom, Pose2& out) {
  if (r.keyframe < 0 || static_cast<size_t>(r.keyframe) >= path.size()) return false;
  const Pose2 kf = toPose2(path[r.keyframe]);
  out = kf.compose(kf_odom[r.keyframe].inverse().compose(r.odom));
  return true;
}
}  // namespace

std::vector<std::pair<double, Pose2>> SlamEngine::trajectory() const {
  std::vector<std::pair<double, Pose2>> out;
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  Pose2 p;
  for (const auto& r : scans_)
    if (poseOnPath(r, path, kf_odom_, p)) out.emplace_back(r.stamp, p);
  return out;
}

std::vector<std::pair<double, Pose2>> SlamEngine::keyframeTrajectory() const {
  std::vector<std::pair<double, Pose2>> out;
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  Pose2 p;
  int last = -1;
  for (const auto& r : scans_) {
    if (r.keyframe == last) continue;  // the first scan of each step is the step's own
    last = r.keyframe;
    if (poseOnPath(r, path, kf_odom_, p)) out.emplace_back(r.stamp, p);
  }
  return out;
}

std::vector<bool> SlamEngine::posesAt(const std::vector<double>& stamps,
                                      std::vector<Pose2>& poses) const {
  constexpr double kTol = 1e-6;
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  std::vector<bool> found(stamps.size(), false);
  poses.assign(stamps.size(), Pose2{});
  const auto less = [](const ScanRecord& r, double t) { return r.stamp < t; };
  for (size_t i = 0; i < stamps.size(); ++i) {
    const double t = stamps[i];
    if (!std::isfinite(t)) continue;
    const ScanRecord* hit = nullptr;
    if (scans_sorted_) {
      auto it = std::lower_bound(scans_.begin(), scans_.end(), t - kTol, less);
      if (it != scans_.end() && it->stamp <= t + kTol) hit = &*it;
    } else {
      for (const auto& r : scans_)
        if (std::fabs(r.stamp - t) <= kTol) hit = &r;
    }
    if (hit) found[i] = poseOnPath(*hit, path, kf_odom_, poses[i]);
  }
  return found;
}

}  // namespace ispace_mapshare
