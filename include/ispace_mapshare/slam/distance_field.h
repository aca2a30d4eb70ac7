/** \file
 * \brief A continuous scan likelihood for scan matching: the distance of a point to the nearest
 * surface element of reference scans (point-to-line along the element's normal), through the
 * likelihood-field model (Thrun): log(z_random / max_range + z_hit exp(-d^2 / 2 sigma^2)).
 *
 * Why not the particle's occupancy grid: MRPT's likelihood field is constant over each cell and
 * places a wall at cell centres, up to half a cell off (5 cm at the paper's 100 mm cells), and
 * beams at grazing angles clear wall cells; a pose is then flat over a cell and biased. The
 * reference scans' exact points locate the structure to a millimetre, so the optimum and its
 * Hessian (the improved proposal's covariance) are meaningful.
 */
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

struct LikelihoodFieldParams {
  double sigma = 0.05;           ///< std-dev of the hit model (m)
  double max_distance = 0.3;     ///< farther than this counts as this far (m)
  double z_hit = 0.95;
  double z_random = 0.05;
  double max_range = 5.0;        ///< of the random model (m)
};

/** \brief A piece of surface seen by a scan: a return, the normal of the structure there ((0, 0)
 * at a corner or an isolated return) and how far along the surface it stands for (half the way
 * to its neighbours, so that sparse returns at grazing angles still tile a wall). */
struct SurfaceElement {
  Point2 point;
  Point2 normal;
  double reach = 0.0;
};

/** \brief The surface elements of every \a stride-th return of a scan whose points are in beam
 * order: normals from the principal direction of up to 15 neighbours on each side within
 * max(\a radius, 2.5 gaps to the neighbours) (a wider base than a few beams: 1 cm range noise over 3 cm tilts a normal by 18
 * degrees), reach 0.6 x the larger gap to the neighbouring elements, within
 * [min_reach, max_reach]. */
std::vector<SurfaceElement> scanElements(const std::vector<Point2>& pts, int stride,
                                         double min_reach, double max_reach,
                                         double radius = 0.25);

/** \brief \a e moved by \a T (point and normal). */
SurfaceElement transformElement(const Pose2& T, const SurfaceElement& e);
/** \brief Every element of \a in moved by \a T, appended to \a out: transformElement's values,
 * with the rotation's cosine and sine taken once. */
void appendTransformed(const Pose2& T, const std::vector<SurfaceElement>& in,
                       std::vector<SurfaceElement>& out);

class DistanceField {
 public:
  /** \brief The field of surface elements (map frame) over a square of half-side \a reach
   * around \a center at cell size \a res: each cell knows the element nearest to its centre, and
   * a query returns its exact distance to that element (point-to-line along the element's normal
   * within its reach along the surface, point-to-point beyond it or without a normal), so the
   * structure is located to a fraction of a millimetre, whatever the cell size. */
  static DistanceField fromElements(double res, const Point2& center, double reach,
                                    const std::vector<SurfaceElement>& elements,
                                    const LikelihoodFieldParams& p);

  /** \brief Distance (m) to the nearest surface element, max_distance beyond it or outside the
   * window. */
  double distance(double x, double y) const;
  /** \brief Sum over \a pts (robot frame) of the log-likelihood at \a pose, every \a stride-th
   * point. */
  double logLikelihood(const std::vector<Point2>& pts, const Pose2& pose, int stride = 1) const;
  /** \brief Gauss-Newton terms of the point-to-surface residuals of \a pts (robot frame) at
   * \a pose, for the points within \a inlier_distance of an element: H = sum J^T J / sigma^2 and
   * g = sum J^T r / sigma^2 over (x, y, yaw). H is the scan's Fisher information: along a
   * corridor it is zero, whatever the noise. Returns the number of inliers. */
  int gaussNewton(const std::vector<Point2>& pts, const Pose2& pose, int stride,
                  double inlier_distance, double sigma, Eigen::Matrix3d& H,
                  Eigen::Vector3d& g) const;
  /** \brief Fraction of \a pts closer than \a radius to the structure at \a pose. */
  double matchedFraction(const std::vector<Point2>& pts, const Pose2& pose, double radius) const;

 private:
  DistanceField() = default;
  void initModel(const LikelihoodFieldParams& p);

  double res_, ox_, oy_;
  int w_ = 0, h_ = 0;
  LikelihoodFieldParams p_;
  double log_floor_, random_term_;
  static constexpr int kLutSize = 512;
  std::vector<double> lut_;  ///< the hit model's log-likelihood over [0, max_distance]
  std::vector<float> d_;  ///< per cell: squared distance of its centre to its element (m^2)
  /** Per cell the nearest surface element, whose exact distance to a query point is returned
   * (interpolating distances would put a flat floor between two cell centres). */
  std::vector<int> nearest_;
  std::vector<SurfaceElement> elements_;
  double elementDistance(int e, double x, double y) const;
  /** The element owning the cell of (x, y), -1 outside the window or for an empty cell. */
  int elementAt(double x, double y) const;
};

}  // namespace ispace_mapshare
