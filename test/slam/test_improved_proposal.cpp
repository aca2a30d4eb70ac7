#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/sim/world.h"
#include "ispace_mapshare/slam/distance_field.h"
#include "ispace_mapshare/slam/improved_proposal.h"

using namespace ispace_mapshare;

namespace {
std::vector<Point2> scanAt(const World2D& w, const Pose2& pose, uint64_t seed = 0,
                           double range = 5.0) {
  LaserSpec spec;
  spec.noise_sigma = seed ? 0.01 : 0.0;
  spec.range_max = range;
  std::mt19937_64 rng(seed);
  return scanToPoints(simulateScan(w, pose, spec, seed ? &rng : nullptr), Pose2{}, range);
}

/** The reference field of a scan taken at \a ref (what a particle builds from its keyframes). */
DistanceField referenceField(const World2D& w, const Pose2& ref, const ProposalParams& p,
                             double range = 5.0) {
  std::vector<SurfaceElement> els;
  for (const SurfaceElement& e :
       scanElements(scanAt(w, ref, 3, range), p.stride, p.tangent_reach, p.max_tangent_reach))
    els.push_back(transformElement(ref, e));
  LikelihoodFieldParams lp;
  lp.sigma = p.match_sigma;
  lp.max_distance = p.match_max_distance;
  return DistanceField::fromElements(p.field_resolution, {ref.x, ref.y}, range + 1.0, els, lp);
}

Eigen::Matrix3d cov(double sxy, double syaw) {
  return Eigen::Vector3d(sxy * sxy, sxy * sxy, syaw * syaw).asDiagonal();
}
}  // namespace

TEST(DistanceField, ElementsGiveExactPointToLineDistances) {
  std::vector<Point2> pts;
  for (double x = -2; x <= 2; x += 0.04) pts.push_back({x, 0.013});
  const auto els = scanElements(pts, 1, 0.1, 0.5);
  EXPECT_NEAR(std::fabs(els[10].normal.y), 1.0, 1e-9);
  const DistanceField f = DistanceField::fromElements(0.05, {0, 0}, 3.0, els, LikelihoodFieldParams{});
  for (double x : {-1.0, -0.33, 0.0, 0.017, 0.5}) {
    EXPECT_NEAR(f.distance(x, 0.013), 0.0, 1e-9) << x;
    EXPECT_NEAR(f.distance(x, 0.043), 0.03, 1e-9) << x;
    EXPECT_NEAR(f.distance(x, -0.05), 0.063, 1e-9) << x;
  }
  EXPECT_NEAR(f.distance(0.0, 1.0), 0.3, 1e-9);  // capped
  // Sparse returns (0.3 m apart, as at grazing angles) still tile the wall.
  std::vector<Point2> sparse;
  for (double x = -2; x <= 2; x += 0.3) sparse.push_back({x, 0.0});
  const auto se = scanElements(sparse, 1, 0.1, 0.5, 0.7);
  const DistanceField g = DistanceField::fromElements(0.05, {0, 0}, 3.0, se, LikelihoodFieldParams{});
  EXPECT_NEAR(g.distance(0.15, 0.02), 0.02, 1e-9);
  // A corner has no normal: point-to-point there.
  const std::vector<Point2> corner{{0, 1}, {0, 0.5}, {0, 0}, {0.5, 0}, {1, 0}};
  const auto ce = scanElements(corner, 1, 0.1, 0.5, 2.0);
  EXPECT_EQ(ce[2].normal.x, 0.0);
  EXPECT_EQ(ce[2].normal.y, 0.0);
}

TEST(DistanceField, EachCellIsOwnedByTheElementNearestItsCentre) {
  // Against brute force: the element nearest (Euclidean) to the centre of a query's cell, if
  // within max_distance, gives the distance (point-to-line within its reach, else to its point).
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 4.0), ang(-kPi, kPi);
  std::vector<SurfaceElement> els;
  for (int k = 0; k < 300; ++k) {
    const double a = ang(rng);
    els.push_back({{u(rng), u(rng)},
                   k % 5 ? Point2{std::cos(a), std::sin(a)} : Point2{0, 0},
                   0.05 + 0.1 * (k % 3)});
  }
  LikelihoodFieldParams lp;
  lp.max_distance = 0.2;
  const double res = 0.05;
  const DistanceField f = DistanceField::fromElements(res, {2, 2}, 10.0, els, lp);
  double ox = 1e9, oy = 1e9;
  for (const auto& e : els) {
    ox = std::min(ox, e.point.x);
    oy = std::min(oy, e.point.y);
  }
  ox -= lp.max_distance;
  oy -= lp.max_distance;
  int far = 0, near = 0;
  for (int n = 0; n < 20000; ++n) {
    const double x = u(rng), y = u(rng);
    const double cx = ox + (std::floor((x - ox) / res) + 0.5) * res;
    const double cy = oy + (std::floor((y - oy) / res) + 0.5) * res;
    int best = -1;
    double b2 = static_cast<float>(lp.max_distance * lp.max_distance);  // as the cells start
    for (size_t k = 0; k < els.size(); ++k) {
      const double d2 = dist2(els[k].point, {cx, cy});
      if (d2 < b2) {
        b2 = d2;
        best = static_cast<int>(k);
      }
    }
    double want = lp.max_distance;
    if (best >= 0) {
      const SurfaceElement& e = els[static_cast<size_t>(best)];
      const double vx = x - e.point.x, vy = y - e.point.y;
      const bool line = (e.normal.x != 0 || e.normal.y != 0) &&
                        std::fabs(-e.normal.y * vx + e.normal.x * vy) <= e.reach;
      want = std::min(want, line ? std::fabs(e.normal.x * vx + e.normal.y * vy) : std::hypot(vx, vy));
    }
    (best >= 0 ? near : far)++;
    ASSERT_NEAR(f.distance(x, y), want, 1e-12) << x << " " << y;
  }
  EXPECT_GT(near, 5000);  // both cases tried
  EXPECT_GT(far, 1000);
}

TEST(DistanceField, ElementsMovedTogetherAsOneByOne) {
  // appendTransformed (one cosine and sine for all) gives transformElement's values, bit for bit.
  std::vector<Point2> pts;
  for (int k = 0; k < 50; ++k) pts.push_back({0.1 * k, 0.3 * std::sin(0.2 * k)});
  const auto els = scanElements(pts, 1, 0.1, 0.5);
  const Pose2 T{1.3, -0.7, 2.9};
  std::vector<SurfaceElement> all{transformElement(T, els[0])};
  appendTransformed(T, els, all);
  ASSERT_EQ(all.size(), els.size() + 1);
  for (size_t k = 0; k < els.size(); ++k) {
    const SurfaceElement one = transformElement(T, els[k]), &many = all[k + 1];
    EXPECT_EQ(one.point.x, many.point.x);
    EXPECT_EQ(one.point.y, many.point.y);
    EXPECT_EQ(one.normal.x, many.normal.x);
    EXPECT_EQ(one.normal.y, many.normal.y);
    EXPECT_EQ(one.reach, many.reach);
    const Point2 q = T.transform(els[k].point);
    EXPECT_EQ(q.x, many.point.x);
    EXPECT_EQ(q.y, many.point.y);
  }
}

// In an asymmetric room the proposal finds the true pose from a prediction 0.12 m / 3 deg off
// (the scan noisy, the reference another noisy scan 0.3 m back), with a tight covariance.
TEST(ImprovedProposal, MatchesAndIsConfidentInARoom) {
  World2D w;
  w.addPolyline({{-4, -3}, {4, -3}, {4, 3}, {1, 3}, {1, 1.5}, {-1, 1.5}, {-1, 3}, {-4, 3}}, true);
  w.addBox(2.0, -1.0, 0.6, 0.4);
  const Pose2 truth{0.3, -0.2, 0.4};
  const ProposalParams p;
  const DistanceField f = referenceField(w, {0.0, -0.3, 0.3}, p);
  const auto pts = scanAt(w, truth, 7);
  const Pose2 pred{truth.x + 0.12, truth.y - 0.09, truth.yaw + deg2rad(3.0)};
  const ProposalGaussian r = fitProposal(
      [&](const Pose2& x) { return f.logLikelihood(pts, x, p.stride); }, pred,
      cov(0.2, deg2rad(5)), p,
      [&](const Pose2& x, Eigen::Matrix3d& H, Eigen::Vector3d& g) {
        f.gaussNewton(pts, x, p.stride, 3 * p.match_sigma, p.match_sigma, H, g);
      });
  const PoseError e = poseError(r.mean, truth);
  EXPECT_LT(e.xy, 0.005);
  EXPECT_LT(rad2deg(e.yaw), 0.1);
  EXPECT_LT(std::sqrt(r.covariance(0, 0)), 0.01);
  EXPECT_LT(std::sqrt(r.covariance(2, 2)), deg2rad(0.3));
  EXPECT_LT(r.evaluations, 600);
  EXPECT_GT(f.matchedFraction(pts, r.mean, 0.1), 0.9);
  EXPECT_LT(f.matchedFraction(pts, {truth.x + 1.0, truth.y, truth.yaw + 0.5}, 0.1), 0.5);
}

// A corridor is degenerate along its axis: the proposal keeps the odometry along it (with the
// motion model's uncertainty) and still corrects across it.
TEST(ImprovedProposal, CorridorFallsBackToOdometryAlongIt) {
  World2D w;
  w.addSegment({-30, -1.0}, {30, -1.0});
  w.addSegment({-30, 1.0}, {30, 1.0});
  const ProposalParams p;
  const DistanceField f = referenceField(w, {-0.3, 0.0, 0.0}, p);
  const Pose2 truth{0.0, 0.1, 0.0};
  std::vector<Point2> pts;  // without the farthest returns (edge_margin), as SlamEngine does
  for (const Point2& q : scanAt(w, truth, 9))
    if (std::hypot(q.x, q.y) < 5.0 - p.edge_margin) pts.push_back(q);
  const Pose2 pred{0.25, 0.18, deg2rad(1.0)};  // odometry 0.25 m ahead along, 0.08 m across
  const double s_along = 0.05;
  const ProposalGaussian r = fitProposal(
      [&](const Pose2& x) { return f.logLikelihood(pts, x, p.stride); }, pred,
      cov(s_along, deg2rad(3)), p,
      [&](const Pose2& x, Eigen::Matrix3d& H, Eigen::Vector3d& g) {
        f.gaussNewton(pts, x, p.stride, 3 * p.match_sigma, p.match_sigma, H, g);
      });
  EXPECT_NEAR(r.mean.x, pred.x, 0.02) << "slid along the corridor";
  EXPECT_NEAR(r.mean.y, truth.y, 0.01) << "not corrected across";
  EXPECT_NEAR(r.mean.yaw, truth.yaw, deg2rad(0.2));
  EXPECT_NEAR(std::sqrt(r.covariance(0, 0)), s_along, 0.2 * s_along) << "along: the prior's";
  EXPECT_LT(std::sqrt(r.covariance(1, 1)), 0.01);
}

TEST(ImprovedProposal, SamplesFollowTheCovariance) {
  std::mt19937_64 rng(5);
  const Eigen::Matrix3d c = cov(0.1, 0.05);
  double sx = 0, sy = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const Pose2 q = samplePose({1, 2, 0}, c, rng);
    sx += (q.x - 1) * (q.x - 1);
    sy += (q.yaw) * (q.yaw);
  }
  EXPECT_NEAR(std::sqrt(sx / n), 0.1, 0.005);
  EXPECT_NEAR(std::sqrt(sy / n), 0.05, 0.003);
  // The motion model's covariance turns with the particle's heading.
  const Eigen::Matrix3d r = rotateCovariance(Eigen::Vector3d(0.04, 0.01, 0.001).asDiagonal(), kPi / 2);
  EXPECT_NEAR(r(0, 0), 0.01, 1e-12);
  EXPECT_NEAR(r(1, 1), 0.04, 1e-12);
}


// The default (central differences of the likelihood) does not slide along the corridor either.
TEST(ImprovedProposal, CorridorWithoutGaussNewtonKeepsTheOdometryAlongIt) {
  World2D w;
  w.addSegment({-30, -1.0}, {30, -1.0});
  w.addSegment({-30, 1.0}, {30, 1.0});
  ProposalParams p;
  p.gauss_newton = false;
  const DistanceField f = referenceField(w, {-0.3, 0.0, 0.0}, p);
  const Pose2 truth{0.0, 0.1, 0.0};
  std::vector<Point2> pts;
  for (const Point2& q : scanAt(w, truth, 9))
    if (std::hypot(q.x, q.y) < 5.0 - p.edge_margin) pts.push_back(q);
  const Pose2 pred{0.25, 0.18, deg2rad(1.0)};
  const ProposalGaussian r = fitProposal(
      [&](const Pose2& x) { return f.logLikelihood(pts, x, p.stride); }, pred,
      cov(0.05, deg2rad(3)), p);
  EXPECT_NEAR(r.mean.x, pred.x, 0.03) << "slid along the corridor";
  EXPECT_NEAR(r.mean.y, truth.y, 0.01) << "not corrected across";
  EXPECT_NEAR(r.mean.yaw, truth.yaw, deg2rad(0.2));
}

// Real wheel odometry between two scans of a sparse recording is off by up to 10 deg (measured on
// the SLAM benchmarks' logs): among small things metres away (furniture, pillars; long walls
// would slide into place along themselves) every point is then far from the structure, the
// likelihood flat, and the climb stays. The window search finds the posterior's mode (the motion
// prior stays at the odometry); in a corridor it does not slide.
TEST(ImprovedProposal, WindowSearchRecoversOdometryBeyondTheClimbsReach) {
  World2D w;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> dist(3.0, 10.0), bearing(-kPi, kPi);
  for (int k = 0; k < 60; ++k) {
    const double d = dist(rng), t = bearing(rng);
    w.addBox(d * std::cos(t), d * std::sin(t), 0.3, 0.3);
  }
  const Pose2 truth{0.3, -0.2, 0.4};
  const ProposalParams p;
  const DistanceField f = referenceField(w, {-0.7, -0.3, 0.3}, p, 12.0);
  const auto pts = scanAt(w, truth, 7, 12.0);
  const auto loglik = [&](const Pose2& x) { return f.logLikelihood(pts, x, p.stride); };
  const Pose2 pred{truth.x + 0.2, truth.y - 0.15, truth.yaw + deg2rad(11.0)};
  const Eigen::Matrix3d c = cov(0.05, deg2rad(1.5));  // a motion model that trusts the odometry
  const auto matched = [&](const Pose2& x) {
    return f.matchedFraction(pts, x, 2 * p.field_resolution);
  };
  const ProposalGaussian climbed = fitProposal(loglik, pred, c, p);
  EXPECT_GT(rad2deg(poseError(climbed.mean, truth).yaw), 2.0) << "the climb alone got there";
  EXPECT_LT(matched(climbed.mean), p.search_below);
  int evals = 0;
  searchWindow(loglik, pred, c, p, evals);
  EXPECT_EQ(evals, 25 * 13 * 13);
  const auto coarse = [&](const Pose2& x) { return f.logLikelihood(pts, x, p.search_stride); };
  const ProposalGaussian r = fitProposalSearching(loglik, coarse, matched, pred, c, p);
  EXPECT_GT(r.value, climbed.value);
  const PoseError e = poseError(r.mean, truth);
  EXPECT_LT(e.xy, 0.005);
  EXPECT_LT(rad2deg(e.yaw), 0.1);
  EXPECT_GT(matched(r.mean), 0.85);  // the reference saw other faces of some boxes

  World2D corridor;
  corridor.addSegment({-30, -1.0}, {30, -1.0});
  corridor.addSegment({-30, 1.0}, {30, 1.0});
  const DistanceField g = referenceField(corridor, {-0.3, 0.0, 0.0}, p);
  const Pose2 in{0.0, 0.1, 0.0};
  std::vector<Point2> cp;
  for (const Point2& q : scanAt(corridor, in, 9))
    if (std::hypot(q.x, q.y) < 5.0 - p.edge_margin) cp.push_back(q);
  const Pose2 odo{0.25, -0.05, deg2rad(8.0)};
  const ProposalGaussian q = fitProposalSearching(
      [&](const Pose2& x) { return g.logLikelihood(cp, x, p.stride); },
      [&](const Pose2& x) { return g.logLikelihood(cp, x, p.search_stride); },
      [&](const Pose2& x) { return g.matchedFraction(cp, x, 2 * p.field_resolution); }, odo, c, p);
  EXPECT_NEAR(q.mean.x, odo.x, 0.03) << "slid along the corridor";
  EXPECT_NEAR(q.mean.y, in.y, 0.01);
  EXPECT_NEAR(q.mean.yaw, in.yaw, deg2rad(0.2));
}
