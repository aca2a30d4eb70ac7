#include "ispace_mapshare/ros/visualization.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "ispace_mapshare/ros/conversions.h"

namespace ispace_mapshare {
namespace viz {

namespace {
visualization_msgs::Marker base(const std_msgs::Header& h, const std::string& ns, int id,
                                int type) {
  visualization_msgs::Marker m;
  m.header = h;
  m.ns = ns;
  m.id = id;
  m.type = type;
  m.pose.orientation.w = 1.0;
  return m;
}
geometry_msgs::Point point(const Point2& p) {
  geometry_msgs::Point q;
  q.x = p.x;
  q.y = p.y;
  return q;
}
}  // namespace

visualization_msgs::Marker monitoringRange(const std_msgs::Header& h, int id, const Pose2& pose,
                                           double range) {
  auto m = base(h, "monitoring_range", id, visualization_msgs::Marker::LINE_STRIP);
  m.scale.x = 0.03;
  m.color.b = 1.0;
  m.color.a = 0.6;
  for (int k = 0; k <= 72; ++k)
    m.points.push_back(
        point({pose.x + range * std::cos(k * kPi / 36), pose.y + range * std::sin(k * kPi / 36)}));
  return m;
}

visualization_msgs::Marker covarianceEllipse(const std_msgs::Header& h, int id, const Pose2& pose,
                                             const Eigen::Matrix3d& cov, bool untrusted,
                                             double max_axis) {
  auto m = base(h, "covariance", id, visualization_msgs::Marker::LINE_STRIP);
  m.scale.x = 0.02;
  m.color.r = 1.0;
  m.color.g = untrusted ? 0.0 : 0.5;
  m.color.a = 0.9;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov.topLeftCorner<2, 2>());
  const Eigen::Vector2d ev = es.eigenvalues().cwiseMax(0.0);
  if (!std::isfinite(ev(0)) || !std::isfinite(ev(1))) return m;
  const double a = std::min(max_axis, 3.0 * std::sqrt(ev(1))), b = std::min(max_axis, 3.0 * std::sqrt(ev(0)));
  const Eigen::Vector2d u = es.eigenvectors().col(1), v = es.eigenvectors().col(0);
  for (int k = 0; k <= 72; ++k) {
    const double t = k * kPi / 36;
    const Eigen::Vector2d q = a * std::cos(t) * u + b * std::sin(t) * v;
    m.points.push_back(point({pose.x + q.x(), pose.y + q.y()}));
  }
  return m;
}

visualization_msgs::Marker label(const std_msgs::Header& h, int id, const Pose2& pose,
                                 const std::string& text) {
  auto m = base(h, "labels", id, visualization_msgs::Marker::TEXT_VIEW_FACING);
  m.pose = ros_conv::toPoseMsg(pose);
  m.pose.position.z = 0.5;
  m.scale.z = 0.3;
  m.color.r = m.color.g = m.color.b = m.color.a = 1.0;
  m.text = text;
  return m;
}

visualization_msgs::Marker matchedCells(const std_msgs::Header& h, int id, const Pose2& pose,
                                        const LocalMap& map, const std::vector<int>& cells) {
  auto m = base(h, "matched_cells", id, visualization_msgs::Marker::CUBE_LIST);
  m.scale.x = m.scale.y = map.resolution();
  m.scale.z = 0.02;
  m.color.b = 1.0;
  m.color.a = 0.9;
  for (int c : cells) m.points.push_back(point(pose.transform(map.cellCenter(c))));
  return m;
}

visualization_msgs::Marker candidatePoses(const std_msgs::Header& h, int id,
                                          const std::vector<Pose2>& poses) {
  auto m = base(h, "search_modes", id, visualization_msgs::Marker::LINE_LIST);
  if (poses.empty()) {
    m.action = visualization_msgs::Marker::DELETE;
    return m;
  }
  m.scale.x = 0.04;
  m.color.r = m.color.b = 1.0;
  m.color.a = 0.9;
  for (const Pose2& p : poses) {  // a shaft along the sensor's x axis and a two-line head
    const Point2 tip = p.transform({0.5, 0.0});
    for (const Point2& q : {Point2{0.0, 0.0}, Point2{0.35, 0.1}, Point2{0.35, -0.1}}) {
      m.points.push_back(point(p.transform(q)));
      m.points.push_back(point(tip));
    }
  }
  return m;
}

visualization_msgs::Marker robotScan(const std_msgs::Header& h,
                                     const std::vector<Point2>& points_in_map) {
  auto m = base(h, "robot_scan", 0, visualization_msgs::Marker::POINTS);
  m.scale.x = m.scale.y = 0.04;
  m.color.r = 1.0;
  m.color.a = 0.8;
  for (const auto& q : points_in_map) m.points.push_back(point(q));
  return m;
}

}  // namespace viz
}  // namespace ispace_mapshare
