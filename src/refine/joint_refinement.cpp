#include "ispace_mapshare/refine/joint_refinement.h"

#include "ispace_mapshare/refine/point_batch.h"
#include "ispace_mapshare/refine/robot_target.h"
#include "detail.h"
#include "scan_target.h"
#include "ispace_mapshare/core/parallel.h"

#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <unordered_map>

namespace ispace_mapshare {

namespace {

using Block = std::array<double, 3>;

Block toBlock(const Pose2& p) { return {p.x, p.y, p.yaw}; }
Pose2 toPose(const Block& b) { return {b[0], b[1], wrapAngle(b[2])}; }

using OdometryResidual = refine_detail::RelativePoseResidual;
using refine_detail::evenly;
using refine_detail::ScanTarget;
using refine_detail::facing;
using refine_detail::odomStd;

struct Pair {
  size_t i, j;
  bool loop;
  bool check_overlap;  ///< dropped below min_pair_overlap (loops and the longer sequential links)
  /** A closure of the loop search: where its points overlap too little at a round's gate, its
   * own match (relative, at the search's std-devs, Cauchy) holds the pair instead of nothing. */
  bool closure = false;
  Pose2 relative{};
};

/** Keyframe pairs to match, from the initial poses: `sequential_pairs` previous keyframes at
 * offsets 1, 2, 4, 8, ... (below min_loop_index_gap; beyond the first two only within
 * pair_distance, over at most sequential_max_turn of turning and, like the loops, with
 * min_pair_overlap of their points matched, as is any pair more than pair_distance apart by the
 * odometry), and up to max_pairs earlier ones nearby, from different passes (loop closures). */
std::vector<Pair> selectPairs(const std::vector<RefineKeyframe>& kfs, const JointRefineParams& p) {
  std::vector<Pair> pairs;
  const double d2max = p.pair_distance * p.pair_distance;
  for (size_t j = 1; j < kfs.size(); ++j) {
    size_t offset = 1;
    for (int n = 0; n < p.sequential_pairs && offset <= j &&
                    (n < 2 || offset < static_cast<size_t>(p.min_loop_index_gap));
         ++n, offset *= 2) {
      const size_t i = j - offset;
      double turned = 0.0, travelled = 0.0;  // by the initial poses / by the odometry, i to j
      for (size_t q = i + 1; q <= j; ++q) {
        turned += std::abs(wrapAngle(kfs[q].pose.yaw - kfs[q - 1].pose.yaw));
        const Pose2 z = kfs[q - 1].odom.inverse().compose(kfs[q].odom);
        travelled += std::max(std::hypot(z.x, z.y), kfs[q].travelled);
      }
      if (n >= 2 && (turned > p.sequential_max_turn ||
                     dist2({kfs[i].pose.x, kfs[i].pose.y}, {kfs[j].pose.x, kfs[j].pose.y}) >= d2max))
        continue;
      // Over a long stretch (a gap between keyframes) the initial relative pose is no better
      // known than a loop's: the overlap is checked as for a loop.
      pairs.push_back({i, j, false, n >= 2 || travelled > p.pair_distance});
    }
    std::vector<std::pair<double, size_t>> cand;
    for (size_t i = 0; i + static_cast<size_t>(p.min_loop_index_gap) <= j; ++i) {
      const double d = dist2({kfs[i].pose.x, kfs[i].pose.y}, {kfs[j].pose.x, kfs[j].pose.y});
      if (d < d2max) cand.push_back({d, i});
    }
    std::sort(cand.begin(), cand.end());
    std::vector<size_t> chosen;
    for (const auto& [d, i] : cand) {
      if (static_cast<int>(chosen.size()) >= p.max_pairs) break;
      const bool near_chosen = std::any_of(chosen.begin(), chosen.end(), [&](size_t c) {
        return (c > i ? c - i : i - c) < static_cast<size_t>(p.min_loop_index_gap);
      });
      if (near_chosen) continue;
      chosen.push_back(i);
      pairs.push_back({i, j, true, true});
    }
  }
  return pairs;
}

/** Per static cell of \a map: whether a robot point may correspond with it. A cell without a
 * normal is used (point-to-point) only where the structure is dense around it (a pillar, a
 * corner); an isolated one, e.g. the sparse returns of a wall seen at a grazing angle, would
 * pin the sensor along that wall. */
std::vector<char> usableStaticCells(const LocalMap& map, double radius) {
  const auto& cells = map.staticCells();
  std::vector<char> ok(cells.size(), 0);
  const int rn = std::max(1, static_cast<int>(std::ceil(radius / map.resolution())));
  for (size_t k = 0; k < cells.size(); ++k) {
    if (cells[k].normal.x != 0.0 || cells[k].normal.y != 0.0) {
      ok[k] = 1;
      continue;
    }
    const int ci = cells[k].index % map.width(), cj = cells[k].index / map.width();
    int near = 0;
    for (int j = std::max(0, cj - rn); j <= std::min(map.height() - 1, cj + rn); ++j)
      for (int i = std::max(0, ci - rn); i <= std::min(map.width() - 1, ci + rn); ++i) {
        const int q = map.staticSlot(j * map.width() + i);
        near += q >= 0 && q != static_cast<int>(k) &&
                dist2(cells[q].centroid, cells[k].centroid) <= radius * radius;
      }
    ok[k] = near >= 3;
  }
  return ok;
}

/** The robot points of the keyframes within sensor \a sen's range of it at \a sp (keyframe k
 * at pose_of(k)) matched with its static local map at \a gate, keyframe by keyframe:
 * on_match(k, point, cell) for each correspondence (nearest static cell within the gate,
 * \a usable, on the same surface). Returns the conflicts: points that fall where the sensor saw
 * through and never saw anything (JointRefineParams::free_log_odds, conflict_clearance). */
template <typename PoseOf, typename OnMatch>
size_t matchSensorPoints(const RefineSensor& sen, const std::vector<char>& usable, const Pose2& sp,
                         const std::vector<RefineKeyframe>& kfs, const PoseOf& pose_of,
                         const KeyframeTargets& targets, const JointRefineParams& p, double gate,
                         const OnMatch& on_match) {
  const Pose2 sinv = sp.inverse();
  const double cos_max_normal = std::cos(p.max_normal_angle);
  size_t conflicts = 0;
  for (size_t k = 0; k < kfs.size(); ++k) {
    const Pose2 xk = pose_of(k);
    if (std::hypot(xk.x - sp.x, xk.y - sp.y) > sen.range) continue;
    const Pose2 t = sinv.compose(xk);
    const Transform2 f(t);
    for (size_t s : targets[k].sensor_sources) {
      const Point2& pt = kfs[k].scan[s];
      const Point2 q = f.transform(pt);
      const StaticCell* c = sen.map->nearestStatic(q);
      if (!c || dist2(c->centroid, q) > gate * gate) {
        // A robot return where the sensor saw through and never saw anything (else a person
        // the robot saw there): free space contradicts the pose.
        const int cell = sen.map->cellIndex(q);
        conflicts += cell >= 0 && !c && sen.map->observed(cell) &&
                     sen.map->logOdds(cell) < p.free_log_odds &&
                     !sen.map->hitWithin(cell, p.conflict_clearance);
        continue;
      }
      if (!usable[sen.map->staticSlot(c->index)]) continue;
      if (!sameSurface(q, f.rotate(targets[k].normals[s]), {t.x, t.y}, c->centroid,
                       facing(c->normal, c->centroid, {0, 0}), {0, 0}, cos_max_normal))
        continue;
      on_match(k, pt, *c);
    }
  }
  return conflicts;
}

/** Odometry between two keyframes \a a, \a b, its reading \a z first undone by the systematic
 * errors \a c (OdometryCalibration: scale error, drift per metre, rotation scale error): the
 * true distance d / (1 + c0), the true turn (yaw - c1 d_true) / (1 + c2), the translation turned
 * by half the yaw's correction (it points along the mid-way heading). \a signed_distance: the
 * odometry's travel, negative backwards. */
struct CalibratedOdometryResidual {
  CalibratedOdometryResidual(const Pose2& z, double signed_distance, double inv_xy, double inv_yaw)
      : z_(z), d_(signed_distance), wxy_(inv_xy), wy_(inv_yaw) {}
  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* r) const {
    using std::cos;
    using std::sin;
    const T scale = T(1.0) / (T(1.0) + c[0]);
    const T yaw = (T(z_.yaw) - c[1] * (d_ * scale)) / (T(1.0) + c[2]);
    const T half = T(0.5) * (yaw - T(z_.yaw));
    const T ch = cos(half), sh = sin(half);
    const T zx = scale * (ch * z_.x - sh * z_.y), zy = scale * (sh * z_.x + ch * z_.y);
    refine_detail::relativePoseError(a, b, zx, zy, yaw, wxy_, wy_, r);
    return true;
  }
  Pose2 z_;
  double d_, wxy_, wy_;
};

/** Zero-mean prior on the odometry's systematic errors. */
struct CalibrationPrior {
  explicit CalibrationPrior(const std::array<double, 3>& inv_std) : w_(inv_std) {}
  template <typename T>
  bool operator()(const T* c, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = c[i] * w_[i];
    return true;
  }
  std::array<double, 3> w_;
};

class Refiner {
 public:
  /** \a closures: keyframe pairs the loop search matched, matched here too whatever their
   * distance (as loop pairs: each round checks their overlap). */
  Refiner(const std::vector<RefineKeyframe>& kfs, const std::vector<RefineSensor>& sensors,
          const JointRefineParams& p, const std::vector<LoopClosure>& closures = {},
          const KeyframeTargets* targets = nullptr)
      : kfs_(kfs), sensors_(sensors), p_(p) {
    if (targets) {
      targets->check(kfs, p, "refineJointly");
    } else {
      own_targets_ = std::make_unique<KeyframeTargets>(kfs, p);
      targets = own_targets_.get();
    }
    targets_ = targets;
    for (const RefineKeyframe& k : kfs) x_.push_back(toBlock(k.pose));
    for (const auto& s : sensors) {
      s_.push_back(toBlock(s.pose));
      ddt_.push_back(0.0);
      usable_.push_back(s.map ? usableStaticCells(*s.map, s.map->featureParams().normal_radius)
                              : std::vector<char>{});
    }
    pairs_ = selectPairs(kfs, p);
    double path = 0.0;
    for (size_t k = 1; k < kfs.size(); ++k) {
      const Pose2 z = kfs[k - 1].odom.inverse().compose(kfs[k].odom);
      path += std::max(std::hypot(z.x, z.y), kfs[k].travelled);
    }
    const std::array<double, 3> stds{p.odom_scale_std, p.odom_drift_std,
                                     p.odom_rotation_scale_std};
    for (int i = 0; i < 3; ++i)
      if (stds[i] > 0)
        calib_inv_std_[i] = 1.0 / stds[i];
      else
        calib_held_.push_back(i);
    calibrate_ = p.odom_calibration && p.refine_path && path >= p.odom_calibration_min_path &&
                 calib_held_.size() < 3;
    for (const LoopClosure& c : closures) {
      if (!c.used) continue;
      auto it = std::find_if(pairs_.begin(), pairs_.end(),
                             [&](const Pair& q) { return q.i == c.i && q.j == c.j; });
      if (it == pairs_.end()) it = pairs_.insert(pairs_.end(), {c.i, c.j, true, true});
      it->closure = true;
      it->relative = c.relative;
    }
  }

  /** The first round's report whose solve failed or whose cost is not finite; "" if none. */
  const std::string& failure() const { return failure_; }

  /** Coarse to fine, one subsystem at a time, then together: a wide gate admits wrong
   * correspondences, and with every pose free they drag the robot path and the sensors along
   * together (measured on the paper scenario: from the true poses to 3.4 cm / 0.8 deg off).
   * (1) the robot path alone (odometry + scan pairs), every gate (unless refine_path is off);
   * (2) each sensor against that path held fixed, every gate; (3) `joint_rounds` rounds of
   * everything together at the finest gate, where the sensors also move the path (default 0). */
  void run(JointRefineResult& res) {
    const double fine = p_.gates.back();
    if (p_.refine_path)
      for (double g : p_.gates) solve(g, true, false, false, res);
    const bool sensors = p_.use_sensors && !sensors_.empty();
    if (sensors) {
      for (double g : p_.gates) solve(g, false, true, true, res);
      for (int k = 0; k < p_.joint_rounds; ++k) solve(fine, true, true, false, res);
    }
    finish(sensors, res);
  }

  /** Stage (3) alone (refineJointRounds), the odometry calibration started at \a start: with
   * refine_path off, the problem of the path's own refinement (its loop closures, the
   * calibration) would not be there, and the rounds would bend the path towards the
   * uncalibrated odometry. */
  void runJoint(const OdometryCalibration& start, JointRefineResult& res) {
    // (A term held at zero there is zero in start too.)
    if (calibrate_ && start.estimated)
      calib_ = {start.scale_error, start.drift, start.rotation_scale_error};
    const bool sensors = p_.use_sensors && !sensors_.empty();
    for (int k = 0; k < p_.joint_rounds; ++k) solve(p_.gates.back(), true, sensors, false, res);
    finish(sensors, res);
  }

 private:
  /** The sensors' covariance and observability at the solution, finest gate (and the scan
   * pairs counted there, the odometry calibration's std-devs); the result's poses. */
  void finish(bool sensors, JointRefineResult& res) {
    solve(p_.gates.back(), p_.refine_path || p_.count_pairs, sensors, false, res,
          /*evaluate_only=*/true);
    for (const auto& b : x_) res.keyframes.push_back(toPose(b));
    res.odometry.estimated = calibrate_;
    res.odometry.scale_error = calib_[0];
    res.odometry.drift = calib_[1];
    res.odometry.rotation_scale_error = calib_[2];
  }

  /** One round: correspondences at \a gate, then a Ceres solve (or only the observability). */
  void solve(double gate, bool pairs, bool sensors, bool path_fixed, JointRefineResult& res,
             bool evaluate_only = false) {
    ceres::Problem problem;
    // Cauchy at the gate's scale early (wide basin), at 2 sigma at the end.
    const double scale = std::max(2.0, gate / (2.0 * p_.point_sigma));
    std::vector<std::vector<ceres::ResidualBlockId>> sensor_blocks(sensors_.size());
    if (pairs) {
      addOdometry(problem);
      res.scan_pairs = addScanPairs(problem, scale, gate, res);
    }
    if (sensors) addSensors(problem, scale, gate, sensor_blocks, res);
    for (auto& b : x_)
      if (problem.HasParameterBlock(b.data()) && (path_fixed || &b == &x_[0]))
        problem.SetParameterBlockConstant(b.data());
    if (evaluate_only) {
      observability(problem, sensor_blocks, res);
      if (calibrate_ && pairs) calibrationStd(problem, res.odometry);
      return;
    }
    if (problem.NumResidualBlocks() == 0) return;
    const ceres::Solver::Options so =
        refine_detail::sparseOptions(p_.solver_iterations, p_.threads);
    ceres::Solver::Summary sum;
    ceres::Solve(so, &problem, &sum);
    res.initial_cost = sum.initial_cost;
    res.final_cost = sum.final_cost;
    res.message = sum.BriefReport();
    if ((!sum.IsSolutionUsable() || !std::isfinite(sum.final_cost)) && failure_.empty())
      failure_ = res.message;
  }

  /** A new loss per block (the problem owns and deletes it), or none: quadratic. */
  ceres::LossFunction* odometryLoss() const {
    return p_.odom_huber > 0 ? new ceres::HuberLoss(p_.odom_huber) : nullptr;
  }

  void addOdometry(ceres::Problem& problem) {
    for (size_t k = 1; k < kfs_.size(); ++k) {
      const Pose2 z = kfs_[k - 1].odom.inverse().compose(kfs_[k].odom);
      const double lin = std::max(std::hypot(z.x, z.y), kfs_[k].travelled);
      const double ang = std::max(std::abs(z.yaw), kfs_[k].turned);
      const double sxy = odomStd(p_.odom_a1, p_.odom_a2, lin, ang, p_.odom_min_std_xy);
      const double syaw = odomStd(p_.odom_a3, p_.odom_a4, lin, ang, p_.odom_min_std_yaw);
      if (!calibrate_) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<OdometryResidual, 3, 3, 3>(
                                     new OdometryResidual(z, 1.0 / sxy, 1.0 / syaw)),
                                 odometryLoss(), x_[k - 1].data(), x_[k].data());
        continue;
      }
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<CalibratedOdometryResidual, 3, 3, 3, 3>(
              new CalibratedOdometryResidual(z, z.x < 0 ? -lin : lin, 1.0 / sxy, 1.0 / syaw)),
          odometryLoss(), x_[k - 1].data(), x_[k].data(), calib_.data());
    }
    if (!calibrate_) return;
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CalibrationPrior, 3, 3>(
                                 new CalibrationPrior(calib_inv_std_)),
                             nullptr, calib_.data());
    if (!calib_held_.empty())
      problem.SetManifold(calib_.data(), new ceres::SubsetManifold(3, calib_held_));
  }

  /** The calibration's std-devs from the information of the whole path problem about it (the
   * poses marginalised): J^T J over every free block, the calibration's last, factored once
   * (sparse LDL^T) and solved for the calibration's columns. A rank-deficient path (a pivot
   * below 1e-10 of the largest) gives none. ceres::Covariance's sparse QR gave the same std-devs
   * to the report's six digits (a random building, profiles paper and real) at three times the
   * cost (measured on the paper scenario: 0.066 s of a 0.3 s path stage, now 0.022 s). */
  void calibrationStd(ceres::Problem& problem, OdometryCalibration& out) {
    std::vector<double*> blocks;
    for (auto& b : x_)
      if (problem.HasParameterBlock(b.data()) && !problem.IsParameterBlockConstant(b.data()))
        blocks.push_back(b.data());
    blocks.push_back(calib_.data());
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = blocks;
    eo.num_threads = refine_detail::solverThreads(p_.threads);
    ceres::CRSMatrix jac;
    if (!problem.Evaluate(eo, nullptr, nullptr, nullptr, &jac)) return;
    const int free = 3 - static_cast<int>(calib_held_.size());  // the calibration's tangent size
    const int n = jac.num_cols;
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(jac.values.size());
    for (int r = 0; r < jac.num_rows; ++r)
      for (int q = jac.rows[r]; q < jac.rows[r + 1]; ++q)
        t.emplace_back(r, jac.cols[q], jac.values[q]);
    Eigen::SparseMatrix<double> j(jac.num_rows, n);
    j.setFromTriplets(t.begin(), t.end());
    const Eigen::SparseMatrix<double> h = Eigen::SparseMatrix<double>(j.transpose() * j);
    const Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(h);
    if (ldlt.info() != Eigen::Success) return;
    const Eigen::VectorXd d = ldlt.vectorD();
    if (!(d.minCoeff() > 1e-10 * d.maxCoeff())) return;
    Eigen::MatrixXd e = Eigen::MatrixXd::Zero(n, free);
    for (int c = 0; c < free; ++c) e(n - free + c, c) = 1.0;
    const Eigen::MatrixXd x = ldlt.solve(e);
    std::array<double, 3> var{0, 0, 0};
    for (int i = 0, c = 0; i < 3; ++i)
      if (std::find(calib_held_.begin(), calib_held_.end(), i) == calib_held_.end()) {
        var[i] = x(n - free + c, c);
        ++c;
      }
    out.scale_error_std = std::sqrt(std::max(0.0, var[0]));
    out.drift_std = std::sqrt(std::max(0.0, var[1]));
    out.rotation_scale_error_std = std::sqrt(std::max(0.0, var[2]));
  }

  /** Robot scan <-> robot scan, point-to-line: one residual block per keyframe pair, robust
   * per point (PointBatchCost, the Cauchy loss at \a scale). */
  size_t addScanPairs(ceres::Problem& problem, double scale, double gate, JointRefineResult& res) {
    size_t used = 0;
    res.rejected_pairs = 0;
    res.loop_pairs = 0;
    res.held_closures = 0;
    // The correspondences of each pair on the threads (each pair its own), the blocks in order.
    std::vector<std::vector<PointCorrespondence>> pair_corr(pairs_.size());
    parallelFor(pairs_.size(), p_.threads, [&](size_t n, int) {
      const Pair& pr = pairs_[n];
      const Pose2 tij = toPose(x_[pr.i]).inverse().compose(toPose(x_[pr.j]));
      const ScanTarget& ti = (*targets_)[pr.i];
      const ScanTarget& tj = (*targets_)[pr.j];
      std::vector<PointCorrespondence>& corr = pair_corr[n];
      const Transform2 f(tij);
      for (size_t s : tj.sources) {
        const Point2 q = f.transform(tj.points[s]);
        const int m = ti.nearest(q, gate);
        if (m >= 0 && sameSurface(q, f.rotate(tj.normals[s]), {tij.x, tij.y}, ti.points[m],
                                  ti.normals[m], {0, 0}, cos_max_normal_))
          corr.push_back({tj.points[s], ti.points[m], ti.normals[m], 1.0 / p_.point_sigma});
      }
    });
    for (size_t n = 0; n < pairs_.size(); ++n) {
      const Pair& pr = pairs_[n];
      std::vector<PointCorrespondence>& corr = pair_corr[n];
      const double sources = static_cast<double>((*targets_)[pr.j].sources.size());
      if (pr.check_overlap && corr.size() < p_.min_pair_overlap * sources) {
        if (pr.closure) {
          // Measured on aces (own odometry): the loop search's closures put the path 0.41 m
          // from the truth (4.1 m before); dropped as their overlap fell at the finer gates
          // (59 loops at 0.3 m, 16 at 0.05 m), the chain sprang back open to 3.1 m.
          using ClosureResidual = refine_detail::RelativePoseResidual;  // as in the loop graph
          problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ClosureResidual, 3, 3, 3>(
                                       new ClosureResidual(pr.relative, 1.0 / p_.loop.sigma_xy,
                                                           1.0 / p_.loop.sigma_yaw)),
                                   new ceres::CauchyLoss(1.0), x_[pr.i].data(), x_[pr.j].data());
          ++res.held_closures;
        }
        res.rejected_pairs += pr.loop;  // the loops' (reported as such)
        continue;
      }
      if (!corr.empty())
        problem.AddResidualBlock(new PointBatchCost(std::move(corr), scale), nullptr,
                                 x_[pr.i].data(), x_[pr.j].data());
      ++used;
      res.loop_pairs += pr.loop;
    }
    return used;
  }

  /** Robot scan <-> each sensor's static local map: one residual block per sensor and keyframe
   * (PointBatchCost); the detections of the robot (addDetections), one block per detection.
   * Every correspondence robust on its own: the Cauchy loss at \a scale. */
  void addSensors(ceres::Problem& problem, double scale, double gate,
                  std::vector<std::vector<ceres::ResidualBlockId>>& blocks,
                  JointRefineResult& res) {
    for (size_t si = 0; si < sensors_.size(); ++si) {
      const RefineSensor& sen = sensors_[si];
      RefinedSensor& out = res.sensors[si];
      if (!sen.map) continue;
      const Pose2 sp = toPose(s_[si]);
      // A centroid is where the sensor's hits fell in its cell, not where the robot's point
      // fell: point-to-point residuals carry the cell's own spread.
      const double sigma = p_.sensor_point_sigma > 0 ? p_.sensor_point_sigma : p_.point_sigma;
      const double pp_sigma = std::max(sigma, 0.5 * sen.map->resolution());
      std::vector<std::pair<size_t, std::vector<PointCorrespondence>>> per_keyframe;
      size_t corr = 0;
      const size_t conflicts = matchSensorPoints(
          sen, usable_[si], sp, kfs_, [this](size_t k) { return toPose(x_[k]); }, *targets_, p_,
          gate, [&](size_t k, const Point2& pt, const StaticCell& c) {
            if (per_keyframe.empty() || per_keyframe.back().first != k)
              per_keyframe.emplace_back(k, std::vector<PointCorrespondence>{});
            PointCorrespondence pc{pt, c.centroid, c.normal};
            pc.inv_sigma = 1.0 / (pc.line() ? sigma : pp_sigma);
            per_keyframe.back().second.push_back(pc);
            ++corr;
          });
      out.keyframes = per_keyframe.size();
      out.residuals = corr;
      out.conflicts = conflicts;
      out.consistent = out.conflictRatio() <= p_.max_conflict_ratio;
      const size_t det_points = addDetections(problem, scale, gate, si, blocks[si], out);
      if (static_cast<int>(corr + det_points) < p_.min_sensor_points) {
        for (ceres::ResidualBlockId b : blocks[si]) problem.RemoveResidualBlock(b);
        blocks[si].clear();
        out.detections = 0;
        continue;
      }
      for (auto& [k, batch] : per_keyframe)
        blocks[si].push_back(problem.AddResidualBlock(new PointBatchCost(std::move(batch), scale),
                                                      nullptr, s_[si].data(), x_[k].data()));
    }
  }

  /** The returns of sensor \a si's robot detections that lie within the gate of the robot's
   * outline (a detection whose median return is farther is left out): their distance to the
   * outline, on the sensor's pose and its clock offset. Returns how many were added. */
  size_t addDetections(ceres::Problem& problem, double scale, double gate, size_t si,
                       std::vector<ceres::ResidualBlockId>& blocks, RefinedSensor& out) {
    const RefineSensor& sen = sensors_[si];
    out.detections = 0;
    if (sen.detections.empty()) return 0;
    const Pose2 sp = toPose(s_[si]);
    const double g = std::max(gate, 2.0 * p_.detection_sigma);
    size_t added = 0;
    std::vector<size_t> use;
    for (const RefineSensor::Detection& d : sen.detections) {
      if (d.keyframe >= x_.size()) continue;
      const Pose2 robot = toPose(x_[d.keyframe]).compose(d.delta);
      if (footprintMedianDistance(d.points, robot, d.velocity, sp, ddt_[si], p_.footprint) > g)
        continue;
      use = evenly(d.points.size(), p_.detection_points);
      std::vector<Point2> returns;
      for (size_t q : use) returns.push_back(d.points[q]);
      blocks.push_back(problem.AddResidualBlock(
          new FootprintBatchCost(std::move(returns), robot, d.velocity, &p_.footprint,
                                 1.0 / p_.detection_sigma, scale),
          nullptr, s_[si].data(), &ddt_[si]));
      added += use.size();
      ++out.detections;
    }
    if (added && sen.clock_fixed) {
      problem.SetParameterBlockConstant(&ddt_[si]);
    } else if (added) {
      blocks.push_back(problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<ClockPrior, 1, 1>(
              new ClockPrior(0.0, 1.0 / std::max(1e-4, sen.clock_offset_std))),
          nullptr, &ddt_[si]));
    }
    return added;
  }

  /** Per sensor: the information of its own residuals about its pose, the covariance and the
   * weakest direction. */
  void observability(ceres::Problem& problem,
                     const std::vector<std::vector<ceres::ResidualBlockId>>& blocks,
                     JointRefineResult& res) {
    for (size_t si = 0; si < sensors_.size(); ++si) {
      RefinedSensor& out = res.sensors[si];
      out.pose = toPose(s_[si]);
      // ddt moves the robot forward in time: the sensor's clock is that much less ahead.
      out.clock_offset = sensors_[si].clock_offset - ddt_[si];
      if (blocks[si].empty()) continue;
      out.refined = true;
      // The pose's information, with the clock offset (when detections are used) marginalised:
      // what the residuals say about the pose whatever the offset.
      out.clock_fixed = sensors_[si].clock_fixed;
      const bool clock = problem.HasParameterBlock(&ddt_[si]) && !out.clock_fixed;
      std::vector<double*> params{s_[si].data()};
      if (clock) params.push_back(&ddt_[si]);
      std::vector<double> r;
      const Eigen::Matrix4d h4 = refine_detail::information(problem, params, blocks[si], r);
      Eigen::Matrix3d h = h4.topLeftCorner<3, 3>();
      if (clock && h4(3, 3) > 0.0)
        h -= h4.topRightCorner<3, 1>() * h4.bottomLeftCorner<1, 3>() / h4(3, 3);
      double ss = 0;
      for (double v : r) ss += v * v;
      const double dof = std::max(1.0, static_cast<double>(r.size()) - 3.0);
      const double unit_var = std::max(1e-4, ss / dof);
      out.rms = std::sqrt(ss / std::max<size_t>(1, r.size())) * p_.point_sigma;
      // Pseudo-inverse: a direction without information gets a huge variance.
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(h);
      Eigen::Vector3d inv = Eigen::Vector3d::Zero();
      for (int q = 0; q < 3; ++q)
        inv(q) = es.eigenvalues()(q) > 1e-9 * std::max(1.0, es.eigenvalues()(2))
                     ? 1.0 / es.eigenvalues()(q)
                     : 1e6;
      out.covariance =
          unit_var * es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
      if (out.clock_fixed && problem.HasParameterBlock(&ddt_[si])) {  // the shift it could be
        const Eigen::Vector2d v(sensors_[si].clock_velocity.x, sensors_[si].clock_velocity.y);
        out.covariance.topLeftCorner<2, 2>() +=
            std::pow(sensors_[si].clock_offset_std, 2) * v * v.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> ex(out.covariance.topLeftCorner<2, 2>());
      out.weak_std_xy = std::sqrt(std::max(0.0, ex.eigenvalues()(1)));
      double dir = std::atan2(ex.eigenvectors()(1, 1), ex.eigenvectors()(0, 1));
      if (dir < 0) dir += kPi;
      if (dir >= kPi) dir -= kPi;
      out.weak_direction = dir;
      out.yaw_std = std::sqrt(std::max(0.0, out.covariance(2, 2)));
      out.observable = out.weak_std_xy <= p_.unobservable_std_xy &&
                       out.yaw_std <= p_.unobservable_std_yaw &&
                       static_cast<int>(r.size()) >= p_.min_observable_residuals;
    }
  }

  const std::vector<RefineKeyframe>& kfs_;
  const std::vector<RefineSensor>& sensors_;
  const JointRefineParams& p_;
  const double cos_max_normal_ = std::cos(p_.max_normal_angle);  ///< (the scan pairs')
  std::unique_ptr<KeyframeTargets> own_targets_;  ///< when none were given
  std::string failure_;                           ///< (failure())
  const KeyframeTargets* targets_ = nullptr;
  std::vector<Block> x_, s_;
  std::vector<double> ddt_;  ///< per sensor: robot time added to its detections (s)
  bool calibrate_ = false;   ///< the odometry's systematic errors estimated (calib_)
  std::array<double, 3> calib_{0.0, 0.0, 0.0};
  std::array<double, 3> calib_inv_std_{0.0, 0.0, 0.0};  ///< their priors (0: held)
  std::vector<int> calib_held_;  ///< held at zero (a prior's std-dev 0)
  std::vector<Pair> pairs_;
  std::vector<std::vector<char>> usable_;  ///< per sensor, per static cell
};

}  // namespace

namespace {
/** The input as the result: nothing refined (ok false). */
JointRefineResult unrefined(const std::vector<RefineKeyframe>& keyframes,
                            const std::vector<RefineSensor>& sensors) {
  JointRefineResult res;
  for (const auto& s : sensors) {
    RefinedSensor r;
    r.id = s.id;
    r.before = r.pose = s.pose;
    r.clock_offset = s.clock_offset;
    res.sensors.push_back(r);
  }
  for (const auto& k : keyframes) res.keyframes.push_back(k.pose);
  return res;
}

/** The result before any solve (the input's poses), false with the reason when the input
 * cannot be refined. */
bool startResult(const std::vector<RefineKeyframe>& keyframes,
                 const std::vector<RefineSensor>& sensors, const JointRefineParams& p,
                 JointRefineResult& res) {
  res = unrefined(keyframes, sensors);
  if (keyframes.size() < 2) {
    res.message = "fewer than two keyframes: nothing to refine";
    return false;
  }
  const std::string bad = nonFiniteInput(keyframes, sensors);
  if (!bad.empty()) {
    res.message = bad + ": nothing refined";
    return false;
  }
  if (p.gates.empty() || p.point_sigma <= 0.0) {
    res.message = "no correspondence gates or a non-positive point_sigma";
    return false;
  }
  res.keyframes.clear();
  return true;
}

/** Sets \a res ok; or back to the input (ok false, the reason) when a solve failed (\a failure,
 * its report) or the solution is not finite. */
void finishResult(const std::vector<RefineKeyframe>& keyframes,
                  const std::vector<RefineSensor>& sensors, const std::string& failure,
                  JointRefineResult& res) {
  bool finite = true;
  for (const Pose2& k : res.keyframes) finite = finite && k.isFinite();
  for (const RefinedSensor& s : res.sensors) finite = finite && s.pose.isFinite();
  if (finite && failure.empty()) {
    res.ok = true;
    return;
  }
  const std::string why = failure.empty() ? "the solution is not finite (" + res.message + ")"
                                          : "a solve failed (" + failure + ")";
  res = unrefined(keyframes, sensors);
  res.message = why + ": nothing refined";
}
}  // namespace

std::string nonFiniteInput(const std::vector<RefineKeyframe>& keyframes,
                           const std::vector<RefineSensor>& sensors) {
  const auto finite = [](const Pose2& q) { return q.isFinite(); };
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const RefineKeyframe& f = keyframes[k];
    const char* what = !finite(f.pose)                   ? "pose"
                       : !finite(f.odom)                 ? "odometry"
                       : !std::isfinite(f.stamp)         ? "stamp"
                       : !std::isfinite(f.travelled + f.turned) ? "travel since the previous"
                                                                : nullptr;
    if (what) return "keyframe " + std::to_string(k) + "'s " + what + " is not finite";
  }
  for (const RefineSensor& s : sensors) {
    bool detections = true;
    for (const auto& d : s.detections) {
      detections = detections && finite(d.delta) && finite(d.velocity);
      for (const Point2& q : d.points) detections = detections && std::isfinite(q.x + q.y);
    }
    const char* what = !finite(s.pose)                         ? "pose"
                       : !std::isfinite(s.range)               ? "range"
                       : !std::isfinite(s.clock_offset)        ? "clock offset"
                       : !std::isfinite(s.clock_offset_std)    ? "clock offset's std-dev"
                       : !detections                           ? "detections"
                       : !std::isfinite(s.clock_velocity.x + s.clock_velocity.y) ? "clock velocity"
                                                                : nullptr;
    if (what) return "sensor " + std::to_string(s.id) + "'s " + what + " is not finite";
  }
  return "";
}

KeyframeTargets::KeyframeTargets(const std::vector<RefineKeyframe>& keyframes,
                                 const JointRefineParams& p)
    : targets_(keyframes.size()),
      points_per_scan_(p.points_per_scan),
      sensor_points_per_scan_(p.sensor_points_per_scan),
      normal_radius_(p.normal_radius),
      max_line_rms_(p.max_line_rms) {
  parallelFor(keyframes.size(), p.threads,
              [&](size_t k, int) { targets_[k].build(keyframes[k].scan, p); });
}

KeyframeTargets::~KeyframeTargets() = default;

void KeyframeTargets::check(const std::vector<RefineKeyframe>& keyframes,
                            const JointRefineParams& p, const char* who) const {
  const auto fail = [who](const std::string& why) {
    throw std::invalid_argument(std::string(who) + ": the keyframe targets given " + why);
  };
  if (keyframes.size() != targets_.size())
    fail("are of " + std::to_string(targets_.size()) + " keyframes, not " +
         std::to_string(keyframes.size()));
  if (p.points_per_scan != points_per_scan_ ||
      p.sensor_points_per_scan != sensor_points_per_scan_ || p.normal_radius != normal_radius_ ||
      p.max_line_rms != max_line_rms_)
    fail("were built with other points_per_scan, sensor_points_per_scan, normal_radius or "
         "max_line_rms");
  // Byte for byte: the targets hold copies of the scans (a NaN is no different from itself).
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const std::vector<Point2>& a = keyframes[k].scan;
    const std::vector<Point2>& b = targets_[k].points;
    if (a.size() != b.size() ||
        (!a.empty() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Point2)) != 0))
      fail("are of another scan at keyframe " + std::to_string(k));
  }
}

const refine_detail::ScanTarget& KeyframeTargets::operator[](size_t k) const {
  return targets_[k];
}

size_t KeyframeTargets::size() const { return targets_.size(); }

SensorMatchCounter::SensorMatchCounter(const std::vector<RefineKeyframe>& keyframes,
                                       const RefineSensor& sensor, const KeyframeTargets& targets,
                                       const JointRefineParams& p)
    : kfs_(keyframes), sensor_(sensor), targets_(targets), p_(p) {
  targets.check(keyframes, p, "SensorMatchCounter");
  if (sensor.map)
    usable_ = usableStaticCells(*sensor.map, sensor.map->featureParams().normal_radius);
}

SensorMatchCount SensorMatchCounter::at(const Pose2& pose) const {
  SensorMatchCount n;
  if (!sensor_.map) return n;
  n.conflicts = matchSensorPoints(
      sensor_, usable_, pose, kfs_, [this](size_t k) { return kfs_[k].pose; }, targets_, p_,
      p_.gates.back(), [&n](size_t, const Point2&, const StaticCell&) { ++n.residuals; });
  return n;
}

JointRefineResult refineJointly(const std::vector<RefineKeyframe>& keyframes,
                                const std::vector<RefineSensor>& sensors,
                                const JointRefineParams& p, const KeyframeTargets* targets) {
  const auto t0 = std::chrono::steady_clock::now();
  JointRefineResult res;
  if (!startResult(keyframes, sensors, p, res)) return res;
  std::vector<RefineKeyframe> closed;  // the keyframes, started where the loop closures put them
  LoopSearchResult loops;
  if (p.refine_path && p.loop.enabled) {
    loops = closeLoops(keyframes, p.loop);
    res.loop_search = loops.counts();
    if (loops.missed) {
      closed = keyframes;
      for (size_t k = 0; k < closed.size(); ++k) closed[k].pose = loops.poses[k];
      res.loop_keyframes = loops.poses;
      res.closures = loops.closures;
    }
  }
  Refiner r(closed.empty() ? keyframes : closed, sensors, p, res.closures, targets);
  r.run(res);
  finishResult(keyframes, sensors, r.failure(), res);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

JointRefineResult refineJointRounds(const std::vector<RefineKeyframe>& keyframes,
                                    const std::vector<RefineSensor>& sensors,
                                    const JointRefineParams& p,
                                    const std::vector<LoopClosure>& closures,
                                    const OdometryCalibration& odometry,
                                    const KeyframeTargets* targets) {
  const auto t0 = std::chrono::steady_clock::now();
  JointRefineResult res;
  if (!startResult(keyframes, sensors, p, res)) return res;
  const std::string bad = closureProblem(closures, keyframes.size());
  if (!bad.empty()) {
    res = unrefined(keyframes, sensors);
    res.message = bad + ": nothing refined";
    return res;
  }
  JointRefineParams q = p;
  q.refine_path = true;  // the path free (and its odometry calibration)
  Refiner r(keyframes, sensors, q, closures, targets);
  r.runJoint(odometry, res);
  res.closures = closures;
  finishResult(keyframes, sensors, r.failure(), res);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

std::vector<std::pair<double, Pose2>> correctTrajectory(
    const std::vector<std::pair<double, Pose2>>& traj, const std::vector<double>& kf_stamps,
    const std::vector<Pose2>& kf_before, const std::vector<Pose2>& kf_after, bool blend) {
  std::vector<std::pair<double, Pose2>> out;
  out.reserve(traj.size());
  for (const auto& [t, pose] : traj) {
    auto it = std::upper_bound(kf_stamps.begin(), kf_stamps.end(), t);
    if (it == kf_stamps.begin()) {
      out.push_back({t, pose});
      continue;
    }
    const size_t k = static_cast<size_t>(it - kf_stamps.begin()) - 1;
    const Pose2 a = kf_after[k].compose(kf_before[k].inverse().compose(pose));
    if (!blend || k + 1 >= kf_stamps.size() || kf_stamps[k + 1] <= kf_stamps[k]) {
      out.push_back({t, a});
      continue;
    }
    const Pose2 b = kf_after[k + 1].compose(kf_before[k + 1].inverse().compose(pose));
    const double f = (t - kf_stamps[k]) / (kf_stamps[k + 1] - kf_stamps[k]);
    out.push_back({t, {a.x + f * (b.x - a.x), a.y + f * (b.y - a.y),
                       wrapAngle(a.yaw + f * wrapAngle(b.yaw - a.yaw))}});
  }
  return out;
}

PathChoice choosePath(double spread_slam, double spread_loops, double spread_refined,
                      double max_increase) {
  const double limit = 1.0 + max_increase;
  const bool graph = spread_loops > 0.0;
  const double lower = graph ? std::min(spread_slam, spread_loops) : spread_slam;
  if (spread_refined <= lower * limit) return PathChoice::kRefined;
  return graph && spread_loops <= spread_slam * limit ? PathChoice::kLoopGraph : PathChoice::kSlam;
}

double mapSpread(const std::vector<RefineKeyframe>& keyframes, const std::vector<Pose2>& poses,
                 double cell, double max_range, int threads) {
  // Nine grids shifted by thirds of a cell: a wall that lies on a cell boundary of one grid
  // (walls at round coordinates, noiseless scans) would count twice there and make an exact
  // path look spread (measured: the perfect-odometry scenario, refined to 1 mm, +6 %).
  constexpr int kShifts = 3;
  std::vector<Point2> at;  // every other point within max_range, in cells
  double lo_x = 0, lo_y = 0, hi_x = 0, hi_y = 0;
  for (size_t k = 0; k < keyframes.size() && k < poses.size(); ++k) {
    const Pose2& T = poses[k];
    const double c = std::cos(T.yaw), s = std::sin(T.yaw);
    const auto& scan = keyframes[k].scan;
    for (size_t n = 0; n < scan.size(); n += 2) {
      const Point2& q = scan[n];
      if (!(std::hypot(q.x, q.y) <= max_range)) continue;
      const Point2 v{(T.x + c * q.x - s * q.y) / cell, (T.y + s * q.x + c * q.y) / cell};
      if (!std::isfinite(v.x) || !std::isfinite(v.y)) continue;
      if (at.empty()) lo_x = hi_x = v.x, lo_y = hi_y = v.y;
      lo_x = std::min(lo_x, v.x), hi_x = std::max(hi_x, v.x);
      lo_y = std::min(lo_y, v.y), hi_y = std::max(hi_y, v.y);
      at.push_back(v);
    }
  }
  if (at.empty()) return 0.0;
  // The distinct cells of each shifted grid: a bitmap over the points' bounding box (48k points
  // per call on the paper scenario; nine hash sets took 0.06 s of the phase after the bag), the
  // keys sorted where the box is too large for one.
  const auto x0 = static_cast<int64_t>(std::floor(lo_x));
  const auto y0 = static_cast<int64_t>(std::floor(lo_y));
  const double w = std::floor(hi_x + 1.0) - static_cast<double>(x0) + 1.0;
  const double h = std::floor(hi_y + 1.0) - static_cast<double>(y0) + 1.0;
  constexpr double kMaxBitmapCells = 64.0 * 1024 * 1024;  // 8 MiB per grid
  const bool bitmap = w * h <= kMaxBitmapCells;
  std::vector<size_t> distinct(kShifts * kShifts, 0);
  parallelFor(distinct.size(), threads, [&](size_t g, int) {
    const double a = static_cast<double>(g / kShifts) / kShifts;
    const double b = static_cast<double>(g % kShifts) / kShifts;
    // Point v's cell in this shifted grid, from the box's corner (x0, y0).
    const auto cellOf = [&](const Point2& v) {
      return std::pair<int64_t, int64_t>{static_cast<int64_t>(std::floor(v.x + a)) - x0,
                                         static_cast<int64_t>(std::floor(v.y + b)) - y0};
    };
    if (bitmap) {
      const auto width = static_cast<uint64_t>(w);
      std::vector<uint64_t> bits((static_cast<uint64_t>(w * h) + 63) / 64, 0);
      for (const Point2& v : at) {
        const auto [ix, iy] = cellOf(v);
        const uint64_t i = static_cast<uint64_t>(iy) * width + static_cast<uint64_t>(ix);
        const uint64_t bit = uint64_t{1} << (i & 63);
        distinct[g] += (bits[i >> 6] & bit) == 0;
        bits[i >> 6] |= bit;
      }
      return;
    }
    std::vector<uint64_t> keys;
    keys.reserve(at.size());
    for (const Point2& v : at) {
      const auto [ix, iy] = cellOf(v);
      keys.push_back((static_cast<uint64_t>(ix) << 32) ^ (static_cast<uint64_t>(iy) & 0xffffffffu));
    }
    std::sort(keys.begin(), keys.end());
    distinct[g] = static_cast<size_t>(std::unique(keys.begin(), keys.end()) - keys.begin());
  });
  size_t total = 0;
  for (size_t n : distinct) total += n;
  return static_cast<double>(total) / (static_cast<double>(at.size()) * distinct.size());
}

}  // namespace ispace_mapshare
