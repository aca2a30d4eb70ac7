// The batched, per-correspondence robust residuals of the joint refinement: their Jacobians,
// their cost (the same as one residual block per point with Ceres' Cauchy loss) and their
// minimum (the same pose).
#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <random>

#include "ispace_mapshare/refine/point_batch.h"
#include "ispace_mapshare/refine/robot_target.h"

namespace ispace_mapshare {
namespace {

std::vector<PointCorrespondence> randomCorrespondences(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-3.0, 3.0), ang(-kPi, kPi);
  std::vector<PointCorrespondence> c;
  for (int k = 0; k < n; ++k) {
    const double a = ang(rng);
    // Every third one point-to-point; residuals from small to far beyond the loss' scale.
    const Point2 n_ = k % 3 == 2 ? Point2{0, 0} : Point2{std::cos(a), std::sin(a)};
    c.push_back({{u(rng), u(rng)}, {u(rng), u(rng)}, n_, k % 2 ? 20.0 : 5.0});
  }
  return c;
}

/** The same residual, one correspondence, for Ceres' autodiff and its own loss. */
struct OnePoint {
  PointCorrespondence c;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    using std::cos;
    using std::sin;
    const T dx = cos(b[2]) * c.p.x - sin(b[2]) * c.p.y + b[0] - a[0];
    const T dy = sin(b[2]) * c.p.x + cos(b[2]) * c.p.y + b[1] - a[1];
    const T qx = cos(a[2]) * dx + sin(a[2]) * dy - c.m.x;
    const T qy = -sin(a[2]) * dx + cos(a[2]) * dy - c.m.y;
    if (c.line()) {
      r[0] = (c.n.x * qx + c.n.y * qy) * c.inv_sigma;
    } else {
      r[0] = qx * c.inv_sigma;
      r[1] = qy * c.inv_sigma;
    }
    return true;
  }
};

ceres::CostFunction* onePoint(const PointCorrespondence& c) {
  if (c.line()) return new ceres::AutoDiffCostFunction<OnePoint, 1, 3, 3>(new OnePoint{c});
  return new ceres::AutoDiffCostFunction<OnePoint, 2, 3, 3>(new OnePoint{c});
}

/** Central differences of \a f's residuals at (a, b), against its analytic Jacobians. */
void expectJacobiansMatch(const ceres::CostFunction& f, const double* a, const double* b) {
  const int n = f.num_residuals();
  std::vector<double> r(n), ja(3 * n), jb(3 * n);
  const double* params[2] = {a, b};
  double* jac[2] = {ja.data(), jb.data()};
  ASSERT_TRUE(f.Evaluate(params, r.data(), jac));
  const double h = 1e-6;
  for (int blk = 0; blk < 2; ++blk)
    for (int k = 0; k < 3; ++k) {
      double pa[3] = {a[0], a[1], a[2]}, pb[3] = {b[0], b[1], b[2]};
      double ma[3] = {a[0], a[1], a[2]}, mb[3] = {b[0], b[1], b[2]};
      (blk ? pb : pa)[k] += h;
      (blk ? mb : ma)[k] -= h;
      std::vector<double> rp(n), rm(n);
      const double* pp[2] = {pa, pb};
      const double* pm[2] = {ma, mb};
      ASSERT_TRUE(f.Evaluate(pp, rp.data(), nullptr));
      ASSERT_TRUE(f.Evaluate(pm, rm.data(), nullptr));
      for (int q = 0; q < n; ++q) {
        const double num = (rp[q] - rm[q]) / (2 * h);
        const double an = (blk ? jb : ja)[q * 3 + k];
        EXPECT_NEAR(an, num, 1e-5 * std::max(1.0, std::abs(num))) << "block " << blk << " col " << k
                                                                   << " row " << q;
      }
    }
}

TEST(PointBatch, AnalyticJacobiansMatchFiniteDifferences) {
  std::mt19937 rng(3);
  const double a[3] = {0.4, -1.2, 0.7}, b[3] = {-0.3, 0.9, -2.1};
  for (double scale : {0.0, 2.0, 7.5}) {
    const PointBatchCost f(randomCorrespondences(rng, 30), scale);
    expectJacobiansMatch(f, a, b);
  }
}

TEST(PointBatch, CostIsTheSumOfEachPointsCauchyLoss) {
  std::mt19937 rng(5);
  const auto corr = randomCorrespondences(rng, 40);
  const double a[3] = {0.1, 0.2, 0.3}, b[3] = {-0.5, 0.4, 1.0};
  const double* params[2] = {a, b};
  for (double scale : {0.0, 2.0}) {
    const PointBatchCost f(corr, scale);
    std::vector<double> r(f.num_residuals());
    ASSERT_TRUE(f.Evaluate(params, r.data(), nullptr));
    double batch = 0, per_point = 0;
    for (double v : r) batch += 0.5 * v * v;
    ceres::CauchyLoss loss(scale > 0 ? scale : 1.0);
    for (const auto& c : corr) {
      std::unique_ptr<ceres::CostFunction> one(onePoint(c));
      double rr[2];
      ASSERT_TRUE(one->Evaluate(params, rr, nullptr));
      const double s = c.line() ? rr[0] * rr[0] : rr[0] * rr[0] + rr[1] * rr[1];
      double rho[3] = {s, 1, 0};
      if (scale > 0) loss.Evaluate(s, rho);
      per_point += 0.5 * rho[0];
    }
    EXPECT_NEAR(batch, per_point, 1e-9 * per_point) << "scale " << scale;
  }
}

TEST(PointBatch, RobustBatchOfAutodiffPartsEqualsTheAnalyticBatch) {
  std::mt19937 rng(7);
  const auto corr = randomCorrespondences(rng, 25);
  std::vector<std::unique_ptr<ceres::CostFunction>> parts;
  for (const auto& c : corr) parts.emplace_back(onePoint(c));
  const RobustBatchCost generic(std::move(parts), 3.0);
  const PointBatchCost analytic(corr, 3.0);
  ASSERT_EQ(generic.num_residuals(), analytic.num_residuals());
  const double a[3] = {1.0, 0.0, -0.4}, b[3] = {0.2, -0.7, 0.9};
  const double* params[2] = {a, b};
  const int n = analytic.num_residuals();
  std::vector<double> r1(n), r2(n), ja1(3 * n), jb1(3 * n), ja2(3 * n), jb2(3 * n);
  double* j1[2] = {ja1.data(), jb1.data()};
  double* j2[2] = {ja2.data(), jb2.data()};
  ASSERT_TRUE(generic.Evaluate(params, r1.data(), j1));
  ASSERT_TRUE(analytic.Evaluate(params, r2.data(), j2));
  for (int q = 0; q < n; ++q) {
    EXPECT_NEAR(r1[q], r2[q], 1e-10);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(ja1[q * 3 + k], ja2[q * 3 + k], 1e-9);
      EXPECT_NEAR(jb1[q * 3 + k], jb2[q * 3 + k], 1e-9);
    }
  }
  expectJacobiansMatch(generic, a, b);
}

TEST(FootprintBatch, EqualsTheAutodiffResidualOfEachReturnWithItsLoss) {
  // Returns on the robot's near sides, beyond its corners, inside it and far off (a leg, a
  // wall), the robot turning and moving, the clock offset non-zero: every branch of the
  // outline's distance, residuals within and far beyond the loss' scale.
  const RobotFootprint fp = RobotFootprint::pioneer3dx();
  const Pose2 robot{2.0, 1.0, 0.6}, vel{0.4, 0.05, 0.3};
  const double s[3] = {-0.5, -1.2, 0.35}, dt[1] = {0.07};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.6, 0.6), far(-2.0, 2.0);
  // The robot at the stamp + dt in the sensor's frame: returns placed around its body there.
  const Pose2 at = robot.compose({vel.x * dt[0], vel.y * dt[0], vel.yaw * dt[0]});
  const Pose2 in_sensor = Pose2{s[0], s[1], s[2]}.inverse().compose(at);
  std::vector<Point2> pts;
  for (int k = 0; k < 40; ++k)
    pts.push_back(in_sensor.transform(k % 5 == 4 ? Point2{far(rng), far(rng)}
                                                  : Point2{u(rng), u(rng)}));
  for (double scale : {0.0, 2.0}) {
    std::vector<std::unique_ptr<ceres::CostFunction>> parts;
    for (const Point2& p : pts)
      parts.emplace_back(new ceres::AutoDiffCostFunction<FootprintResidual, 1, 3, 1>(
          new FootprintResidual(p, robot, vel, &fp, 20.0)));
    const RobustBatchCost reference(std::move(parts), scale);
    const FootprintBatchCost analytic(pts, robot, vel, &fp, 20.0, scale);
    const int n = analytic.num_residuals();
    ASSERT_EQ(n, reference.num_residuals());
    const double* params[2] = {s, dt};
    std::vector<double> r1(n), r2(n), r3(n), js1(3 * n), jt1(n), js2(3 * n), jt2(n);
    double* j1[2] = {js1.data(), jt1.data()};
    double* j2[2] = {js2.data(), jt2.data()};
    ASSERT_TRUE(reference.Evaluate(params, r1.data(), j1));
    ASSERT_TRUE(analytic.Evaluate(params, r2.data(), j2));
    ASSERT_TRUE(analytic.Evaluate(params, r3.data(), nullptr));
    double largest = 0.0;
    for (int q = 0; q < n; ++q) {
      largest = std::max(largest, std::abs(r1[q]));
      EXPECT_NEAR(r1[q], r2[q], 1e-9) << "return " << q << " scale " << scale;
      EXPECT_EQ(r2[q], r3[q]);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(js1[q * 3 + k], js2[q * 3 + k], 1e-8) << q;
      EXPECT_NEAR(jt1[q], jt2[q], 1e-8) << q;
    }
    EXPECT_GT(largest, 4.0);  // some returns far beyond the loss' scale (2)
  }
}

/** One parameter block: a shape the point residuals do not have. */
struct Other {
  template <typename T>
  bool operator()(const T* a, T* r) const {
    r[0] = a[0];
    return true;
  }
};

TEST(PointBatch, RejectsPartsOfDifferentShapes) {
  std::vector<std::unique_ptr<ceres::CostFunction>> parts;
  parts.emplace_back(onePoint({{0, 0}, {1, 0}, {1, 0}, 1.0}));
  parts.emplace_back(new ceres::AutoDiffCostFunction<OnePoint, 1, 3, 3>(
      new OnePoint{{{0, 0}, {1, 0}, {1, 0}, 1.0}}));
  EXPECT_NO_THROW(RobustBatchCost(std::move(parts), 1.0));
  std::vector<std::unique_ptr<ceres::CostFunction>> mixed;
  mixed.emplace_back(onePoint({{0, 0}, {1, 0}, {1, 0}, 1.0}));
  mixed.emplace_back(new ceres::AutoDiffCostFunction<Other, 1, 3>(new Other));
  EXPECT_THROW(RobustBatchCost(std::move(mixed), 1.0), std::invalid_argument);
}

/** Pose B from correspondences with 20 % gross outliers: the batched residuals and one block per
 * point with Ceres' Cauchy loss reach the same minimum (the same cost function). */
TEST(PointBatch, SameMinimumAsOneBlockPerPointWithTheLoss) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-4.0, 4.0), ang(-kPi, kPi), out(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.01);
  const Pose2 truth{0.3, -0.2, 0.15};
  std::vector<PointCorrespondence> corr;
  for (int k = 0; k < 200; ++k) {
    const Point2 m{u(rng), u(rng)};  // in A (fixed at the origin)
    const double a = ang(rng);
    const Point2 n = k % 4 == 3 ? Point2{0, 0} : Point2{std::cos(a), std::sin(a)};
    Point2 p = truth.inverse().transform(m);  // the same point seen from B
    p.x += noise(rng) + (k % 5 == 0 ? out(rng) : 0.0);
    p.y += noise(rng) + (k % 5 == 0 ? out(rng) : 0.0);
    corr.push_back({p, m, n, 1.0 / 0.01});
  }
  const double scale = 2.0;
  auto solve = [&](bool batched) {
    double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
    ceres::Problem problem;
    if (batched) {
      problem.AddResidualBlock(new PointBatchCost(corr, scale), nullptr, a, b);
    } else {
      for (const auto& c : corr)
        problem.AddResidualBlock(onePoint(c), new ceres::CauchyLoss(scale), a, b);
    }
    problem.SetParameterBlockConstant(a);
    ceres::Solver::Options so;
    so.max_num_iterations = 100;
    so.function_tolerance = 1e-14;
    so.gradient_tolerance = 1e-14;
    so.parameter_tolerance = 1e-14;
    ceres::Solver::Summary sum;
    ceres::Solve(so, &problem, &sum);
    return Pose2{b[0], b[1], b[2]};
  };
  const Pose2 one = solve(false), batch = solve(true);
  EXPECT_NEAR(one.x, batch.x, 1e-6);
  EXPECT_NEAR(one.y, batch.y, 1e-6);
  EXPECT_NEAR(one.yaw, batch.yaw, 1e-6);
  EXPECT_LT(poseError(batch, truth).xy, 0.005);  // and the outliers did not pull it
}

TEST(SameSurface, OneFaceSeenFromOneSide) {
  const double cos_max = std::cos(deg2rad(30.0));
  // A wall along x at y = 2 seen from below by both (normals towards the viewers): the same
  // face, even from far apart; its other face seen from above is not.
  EXPECT_TRUE(sameSurface({0, 2}, {0, -1}, {-3, 0}, {0.1, 2}, {0.1, -0.99}, {3, 0}, cos_max));
  EXPECT_FALSE(sameSurface({0, 2}, {0, -1}, {0, 0}, {0, 2.1}, {0, 1}, {0, 4}, cos_max));
  EXPECT_FALSE(sameSurface({0, 2}, {0, -1}, {0, 0}, {0, 2}, {1, 0}, {3, 2}, cos_max));
}

TEST(SameSurface, ACornerSeenFromItsOtherSideIsNotTheSame) {
  const double cos_max = std::cos(deg2rad(30.0));
  // A room's inner corner at (2, 2.1) seen from inside (0.3, 4.3), no normal; the block's outer
  // corner at (2.1, 2.0) seen from the corridor (1.5, 1.0), no normal either: lines of sight
  // 150 deg apart.
  EXPECT_FALSE(sameSurface({2.1, 2.0}, {0, 0}, {1.5, 1.0}, {2.0, 2.1}, {0, 0}, {0.3, 4.3}, cos_max));
  // The same corner seen from two places on one side: lines of sight within 90 deg.
  EXPECT_TRUE(sameSurface({2.0, 2.1}, {0, 0}, {0.3, 4.3}, {2.0, 2.1}, {0, 0}, {-1.0, 3.5}, cos_max));
  // One normal: the other observer must be on the side it faces. The outer wall's face
  // (normal towards the corridor) is not the inner corner the sensor in the room sees.
  EXPECT_FALSE(sameSurface({1.9, 2.0}, {0, -1}, {1.5, 1.0}, {2.0, 2.1}, {0, 0}, {0.3, 4.3}, cos_max));
  EXPECT_TRUE(sameSurface({1.9, 2.1}, {0, 1}, {0.3, 4.3}, {2.0, 2.1}, {0, 0}, {-1.0, 3.5}, cos_max));
  // ... the same with the normal on the other side.
  EXPECT_FALSE(sameSurface({2.0, 2.1}, {0, 0}, {0.3, 4.3}, {1.9, 2.0}, {0, -1}, {1.5, 1.0}, cos_max));
}

}  // namespace
}  // namespace ispace_mapshare
