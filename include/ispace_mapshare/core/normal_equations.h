/** \file
 * \brief The normal equations of a least-squares problem in (x, y, yaw), summed in scalars.
 */
#pragma once

#include <Eigen/Core>

namespace ispace_mapshare {

/** \brief H = sum w J J^T and g = sum w J r over residuals r with Jacobians J (1 x 3).
 *
 * Each term as Eigen computes `H += w * J * J.transpose()` and `g += w * J * r` (add) or
 * `g += w * r * J` (addWeightedResidual), bit for bit ((w J_i) J_j, (w J_i) r, (w r) J_i), without
 * its 3 x 3 temporary: GCC stored that to the stack and read it back in wider loads than it wrote
 * (a store-forwarding stall, measured as a third of the fixed sensors' scan alignment). H's lower
 * triangle is summed and mirrored: what LDLT reads. */
class NormalEquations3 {
 public:
  void add(double w, double j0, double j1, double j2, double r) {
    addH(w * j0, w * j1, w * j2, j0, j1, j2);
    g0_ += (w * j0) * r;
    g1_ += (w * j1) * r;
    g2_ += (w * j2) * r;
  }
  void addWeightedResidual(double w, const Eigen::Vector3d& j, double r) {
    addH(w * j.x(), w * j.y(), w * j.z(), j.x(), j.y(), j.z());
    const double wr = w * r;
    g0_ += wr * j.x();
    g1_ += wr * j.y();
    g2_ += wr * j.z();
  }
  Eigen::Matrix3d H() const {
    Eigen::Matrix3d h;
    h << h00_, h10_, h20_, h10_, h11_, h21_, h20_, h21_, h22_;
    return h;
  }
  Eigen::Vector3d g() const { return {g0_, g1_, g2_}; }

 private:
  void addH(double a0, double a1, double a2, double j0, double j1, double j2) {
    h00_ += a0 * j0;
    h10_ += a1 * j0;
    h11_ += a1 * j1;
    h20_ += a2 * j0;
    h21_ += a2 * j1;
    h22_ += a2 * j2;
  }
  double h00_ = 0, h10_ = 0, h11_ = 0, h20_ = 0, h21_ = 0, h22_ = 0;
  double g0_ = 0, g1_ = 0, g2_ = 0;
};

}  // namespace ispace_mapshare
