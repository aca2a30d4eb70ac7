#include "ispace_mapshare/slam/improved_proposal.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

namespace ispace_mapshare {

double logGaussian(const Pose2& x, const Pose2& m, const Eigen::Matrix3d& inv_cov) {
  const Eigen::Vector3d d(x.x - m.x, x.y - m.y, wrapAngle(x.yaw - m.yaw));
  return -0.5 * d.dot(inv_cov * d);
}

Eigen::Matrix3d addStdFloors(Eigen::Matrix3d cov, double std_xy, double std_yaw) {
  cov(0, 0) += std_xy * std_xy;
  cov(1, 1) += std_xy * std_xy;
  cov(2, 2) += std_yaw * std_yaw;
  return cov;
}

Eigen::Matrix3d rotateCovariance(const Eigen::Matrix3d& local, double yaw) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  R(0, 0) = R(1, 1) = std::cos(yaw);
  R(1, 0) = std::sin(yaw);
  R(0, 1) = -R(1, 0);
  return R * local * R.transpose();
}

namespace {

Pose2 offset(const Pose2& x, const Eigen::Vector3d& d) {
  return {x.x + d.x(), x.y + d.y(), wrapAngle(x.yaw + d.z())};
}

/** Coordinate hill climbing with shrinking steps (GMapping's scan matcher, on the posterior). */
Pose2 climb(const std::function<double(const Pose2&)>& f, const Pose2& start, double& best,
            const ProposalParams& p, int& evals) {
  Pose2 x = start;
  best = f(x);
  ++evals;
  Eigen::Vector3d step(p.step_xy, p.step_xy, p.step_yaw);
  for (int level = 0; level <= p.refinements; ++level) {
    int back = -1;  // the move just made, reversed: where the climb comes from, lower
    for (int it = 0; it < p.max_iterations; ++it) {
      Pose2 arg = x;
      double val = best;
      int moved = -1;
      for (int k = 0; k < 6; ++k) {
        if (k == back) continue;
        Eigen::Vector3d d = Eigen::Vector3d::Zero();
        d[k / 2] = (k % 2 ? -1.0 : 1.0) * step[k / 2];
        const Pose2 c = offset(x, d);
        const double v = f(c);
        ++evals;
        if (v > val) {
          val = v;
          arg = c;
          moved = k;
        }
      }
      if (!(val > best)) break;
      best = val;
      x = arg;
      back = moved ^ 1;
    }
    step *= 0.5;
  }
  return x;
}

}  // namespace

namespace {
/** Gauss-Newton on the scan's residuals plus the motion prior, from \a x; the covariance is the
 * inverse of the combined information. */
void refineGaussNewton(const GaussNewtonTerms& gn, const Pose2& predicted,
                       const Eigen::Matrix3d& prior_info, const ProposalParams& p, Pose2& x,
                       Eigen::Matrix3d& cov) {
  Eigen::Matrix3d H, Ht = prior_info;
  Eigen::Vector3d g;
  for (int it = 0; it <= p.gauss_newton_iterations; ++it) {
    gn(x, H, g);
    H /= p.information_divisor;
    g /= p.information_divisor;
    const Eigen::Vector3d d(x.x - predicted.x, x.y - predicted.y, wrapAngle(x.yaw - predicted.yaw));
    Ht = H + prior_info;
    if (it == p.gauss_newton_iterations) break;
    Eigen::Vector3d step = -Ht.ldlt().solve(g + prior_info * d);
    step[0] = std::max(-p.step_xy, std::min(p.step_xy, step[0]));
    step[1] = std::max(-p.step_xy, std::min(p.step_xy, step[1]));
    step[2] = std::max(-p.step_yaw, std::min(p.step_yaw, step[2]));
    x = offset(x, step);
  }
  cov = Ht.inverse();
}
/** The proposal's standard-deviation floors (min_std_xy, min_std_yaw) added to \a cov. */
Eigen::Matrix3d withFloors(const Eigen::Matrix3d& cov, const ProposalParams& p) {
  return addStdFloors(cov, p.min_std_xy, p.min_std_yaw);
}
}  // namespace

namespace {
ProposalGaussian fitProposalFrom(const std::function<double(const Pose2&)>& loglik,
                                 const Pose2& predicted, const Pose2& start,
                                 const Eigen::Matrix3d& motion_cov, const ProposalParams& p,
                                 const GaussNewtonTerms& gauss_newton) {
  ProposalGaussian g;
  const Eigen::Matrix3d prior_info = motion_cov.inverse();
  const auto f = [&](const Pose2& x) { return loglik(x) + logGaussian(x, predicted, prior_info); };
  double fx = 0.0;
  Pose2 x = climb(f, start, fx, p, g.evaluations);
  g.value = fx;
  if (gauss_newton) {
    Eigen::Matrix3d cov;
    refineGaussNewton(gauss_newton, predicted, prior_info, p, x, cov);
    g.mean = x;
    g.covariance = withFloors(cov, p);
    return g;
  }
  // Hessian of f at x by central differences (1 + 6 + 12 evaluations).
  const Eigen::Vector3d h(p.hessian_xy, p.hessian_xy, p.hessian_yaw);
  double fp[3], fm[3];
  for (int i = 0; i < 3; ++i) {
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[i] = h[i];
    fp[i] = f(offset(x, d));
    fm[i] = f(offset(x, -d));
  }
  Eigen::Matrix3d H;
  Eigen::Vector3d grad;
  for (int i = 0; i < 3; ++i) {
    H(i, i) = (fp[i] - 2.0 * fx + fm[i]) / (h[i] * h[i]);
    grad[i] = (fp[i] - fm[i]) / (2.0 * h[i]);
    for (int j = i + 1; j < 3; ++j) {
      Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
      a[i] = h[i];
      b[j] = h[j];
      const double fpp = f(offset(x, a + b)), fpm = f(offset(x, a - b)),
                   fmp = f(offset(x, -a + b)), fmm = f(offset(x, -a - b));
      H(i, j) = H(j, i) = (fpp - fpm - fmp + fmm) / (4.0 * h[i] * h[j]);
    }
  }
  g.evaluations += 18;
  // Information = -H, never less than the motion prior's (the scan cannot remove knowledge); the
  // eigen-decomposition keeps it positive definite.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(-H);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> prior_es(prior_info);
  const double min_info = prior_es.eigenvalues().minCoeff();
  Eigen::Vector3d lam = es.eigenvalues().cwiseMax(min_info);
  Eigen::Matrix3d info = es.eigenvectors() * lam.asDiagonal() * es.eigenvectors().transpose();
  Eigen::Matrix3d cov = info.inverse();
  // One Newton step from the climb's grid point, kept within the finite-difference steps.
  Eigen::Vector3d step = cov * grad;
  for (int i = 0; i < 3; ++i) step[i] = std::max(-h[i], std::min(h[i], step[i]));
  g.mean = offset(x, step);
  g.covariance = withFloors(cov, p);
  return g;
}

}  // namespace

ProposalGaussian fitProposal(const std::function<double(const Pose2&)>& loglik,
                             const Pose2& predicted, const Eigen::Matrix3d& motion_cov,
                             const ProposalParams& p, const GaussNewtonTerms& gauss_newton) {
  return fitProposalFrom(loglik, predicted, predicted, motion_cov, p, gauss_newton);
}

ProposalGaussian fitProposalSearching(const std::function<double(const Pose2&)>& loglik,
                                      const std::function<double(const Pose2&)>& coarse_loglik,
                                      const std::function<double(const Pose2&)>& matched,
                                      const Pose2& predicted, const Eigen::Matrix3d& motion_cov,
                                      const ProposalParams& p,
                                      const GaussNewtonTerms& gauss_newton) {
  ProposalGaussian g = fitProposal(loglik, predicted, motion_cov, p, gauss_newton);
  if (!(p.search_xy > 0 || p.search_yaw > 0) || matched(g.mean) >= p.search_below) return g;
  const Pose2 start = searchWindow(coarse_loglik, predicted, motion_cov, p, g.evaluations);
  ProposalGaussian h = fitProposalFrom(loglik, predicted, start, motion_cov, p, gauss_newton);
  h.evaluations += g.evaluations;
  return h.value > g.value ? h : g;
}

Pose2 searchWindow(const std::function<double(const Pose2&)>& loglik, const Pose2& predicted,
                   const Eigen::Matrix3d& motion_cov, const ProposalParams& p, int& evaluations) {
  const Eigen::Matrix3d prior_info = motion_cov.inverse();
  const auto cells = [](double half, double step) {
    return step > 0 ? static_cast<int>(std::floor(half / step + 1e-9)) : 0;
  };
  const int nxy = cells(p.search_xy, p.search_xy_step);
  const int nyaw = cells(p.search_yaw, p.search_yaw_step);
  Pose2 best = predicted;
  double value = -std::numeric_limits<double>::infinity();
  for (int a = -nyaw; a <= nyaw; ++a)
    for (int i = -nxy; i <= nxy; ++i)
      for (int j = -nxy; j <= nxy; ++j) {
        const Eigen::Vector3d d(i * p.search_xy_step, j * p.search_xy_step, a * p.search_yaw_step);
        const Pose2 c = offset(predicted, d);
        const double v = loglik(c) + logGaussian(c, predicted, prior_info);
        ++evaluations;
        if (v > value) {
          value = v;
          best = c;
        }
      }
  return best;
}

Pose2 samplePose(const Pose2& mean, const Eigen::Matrix3d& cov, std::mt19937_64& rng) {
  const Eigen::LLT<Eigen::Matrix3d> llt(cov);
  const Eigen::Matrix3d L = llt.matrixL();
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d z(n(rng), n(rng), n(rng));
  const Eigen::Vector3d d = L * z;
  return {mean.x + d.x(), mean.y + d.y(), wrapAngle(mean.yaw + d.z())};
}

}  // namespace ispace_mapshare
