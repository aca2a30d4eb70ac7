#include "ispace_mapshare/core/slope_comparison.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ispace_mapshare {

const char* toString(SlopeStatus s) {
  switch (s) {
    case SlopeStatus::kOk:
      return "ok";
    case SlopeStatus::kNoRepresentativePoints:
      return "local map has no two representative points";
    case SlopeStatus::kNoScanPointNear:
      return "no robot scan point near a representative point";
    case SlopeStatus::kDegenerate:
      return "the two paired scan points coincide";
  }
  return "unknown slope status";
}

namespace {
int nearestIndex(const std::vector<Point2>& pts, const Point2& q, double& d2_out) {
  int best = -1;
  double bd = std::numeric_limits<double>::max();
  for (size_t i = 0; i < pts.size(); ++i) {
    const double d = dist2(pts[i], q);
    if (d < bd) {
      bd = d;
      best = static_cast<int>(i);
    }
  }
  d2_out = bd;
  return best;
}
// The point of the scan polyline around point i closest to q: beams are discrete, so the nearest
// return is up to half a beam spacing from the spot that faces q; interpolating along the
// neighbouring segments (when they are one surface: closer than max_gap) removes that error.
Point2 pairedPoint(const std::vector<Point2>& pts, int i, const Point2& q, double max_gap = 0.2) {
  Point2 best = pts[i];
  double bd = dist2(best, q);
  for (int j : {i - 1, i + 1}) {
    if (j < 0 || j >= static_cast<int>(pts.size())) continue;
    const Point2& a = pts[i];
    const Point2& b = pts[j];
    const double ex = b.x - a.x, ey = b.y - a.y, L2 = ex * ex + ey * ey;
    if (L2 < 1e-12 || L2 > max_gap * max_gap) continue;
    const double t = std::clamp(((q.x - a.x) * ex + (q.y - a.y) * ey) / L2, 0.0, 1.0);
    const Point2 c{a.x + t * ex, a.y + t * ey};
    const double d = dist2(c, q);
    if (d < bd) {
      bd = d;
      best = c;
    }
  }
  return best;
}
}  // namespace

SlopeResult compareSlope(const RepresentativePoints& rep, const std::vector<Point2>& scan,
                         const SlopeComparisonParams& p) {
  SlopeResult out;
  if (!rep.valid || dist2(rep.p1, rep.p2) < 1e-12) return out;
  if (scan.empty()) {
    out.status = SlopeStatus::kNoScanPointNear;
    return out;
  }
  const double map_angle = std::atan2(rep.p2.y - rep.p1.y, rep.p2.x - rep.p1.x);
  const double max_d2 = p.max_association_distance * p.max_association_distance;

  // The original indices are tracked so every iteration measures slopes on original points.
  Pose2 align;  // current alignment applied to the scan (sensor frame)
  std::vector<Point2> moved = scan;
  double total = 0.0;
  const int iters = std::max(1, p.iterations);
  for (int it = 0; it < iters; ++it) {
    double d1, d2;
    const int i1 = nearestIndex(moved, rep.p1, d1);
    const int i2 = nearestIndex(moved, rep.p2, d2);
    if (it == 0) {
      if (d1 > max_d2 || d2 > max_d2) {
        out.status = SlopeStatus::kNoScanPointNear;
        return out;
      }
      out.s1 = scan[i1];
      out.s2 = scan[i2];
      out.assoc_dist1 = std::sqrt(d1);
      out.assoc_dist2 = std::sqrt(d2);
    }
    out.final_assoc_dist = std::sqrt(std::max(d1, d2));
    if (i1 == i2) {
      if (it == 0) {
        out.status = SlopeStatus::kDegenerate;
        return out;
      }
      break;
    }
    // Sub-beam pairing on the moved scan, mapped back to the original scan's frame.
    const Pose2 back = align.inverse();
    const Point2 a = back.transform(pairedPoint(moved, i1, rep.p1));
    const Point2 b = back.transform(pairedPoint(moved, i2, rep.p2));
    if (dist2(a, b) < p.min_separation * p.min_separation) {
      if (it == 0) {
        out.status = SlopeStatus::kDegenerate;
        return out;
      }
      break;
    }
    const double scan_angle = std::atan2(b.y - a.y, b.x - a.x);
    const double diff = wrapAngle(map_angle - scan_angle);
    const double step = wrapAngle(diff - total);
    total = diff;
    if (it + 1 == iters || (it > 0 && std::fabs(step) < p.tolerance)) break;
    // Rotate the scan about the sensor origin (the pose's own degree of freedom) by the slope
    // measured so far, and pair again: once the rotation is compensated the nearest scan points
    // are the ones that correspond to the representative points.
    align = {0.0, 0.0, diff};
    transformPoints(align, scan, moved);
  }
  out.status = SlopeStatus::kOk;
  out.diff = total;
  return out;
}

}  // namespace ispace_mapshare
