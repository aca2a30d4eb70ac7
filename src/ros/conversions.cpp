#include "ispace_mapshare/ros/conversions.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ispace_mapshare {
namespace ros_conv {

sensor_msgs::LaserScan toROS(const LaserScan2D& s, const std::string& frame,
                             const ros::Time& stamp) {
  sensor_msgs::LaserScan m;
  m.header.frame_id = frame;
  m.header.stamp = stamp;
  m.angle_min = static_cast<float>(s.angle_min);
  m.angle_max = static_cast<float>(s.angle_max);
  m.angle_increment = static_cast<float>(s.angle_increment);
  m.range_min = static_cast<float>(s.range_min);
  m.range_max = static_cast<float>(s.range_max);
  m.ranges = s.ranges;
  return m;
}

LaserScan2D fromROS(const sensor_msgs::LaserScan& m) {
  LaserScan2D s;
  s.stamp = m.header.stamp.toSec();
  s.angle_min = m.angle_min;
  s.angle_max = m.angle_max;
  s.angle_increment = m.angle_increment;
  s.range_min = m.range_min;
  s.range_max = m.range_max;
  s.ranges = m.ranges;
  return s;
}

geometry_msgs::Pose toPoseMsg(const Pose2& p) {
  geometry_msgs::Pose m;
  m.position.x = p.x;
  m.position.y = p.y;
  m.orientation.z = std::sin(0.5 * p.yaw);
  m.orientation.w = std::cos(0.5 * p.yaw);
  return m;
}

geometry_msgs::Transform toTransformMsg(const Pose2& p) {
  geometry_msgs::Transform t;
  t.translation.x = p.x;
  t.translation.y = p.y;
  t.rotation.z = std::sin(0.5 * p.yaw);
  t.rotation.w = std::cos(0.5 * p.yaw);
  return t;
}

namespace {
bool yawFromQuaternion(double x, double y, double z, double w, double& yaw) {
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  if (!std::isfinite(n) || std::fabs(n - 1.0) > 1e-3) return false;
  yaw = std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
  return true;
}
}  // namespace

bool fromPoseMsg(const geometry_msgs::Pose& m, Pose2& out) {
  double yaw;
  if (!yawFromQuaternion(m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w, yaw))
    return false;
  out = {m.position.x, m.position.y, yaw};
  return out.isFinite();
}

bool fromTransformMsg(const geometry_msgs::Transform& m, Pose2& out) {
  double yaw;
  if (!yawFromQuaternion(m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w, yaw)) return false;
  out = {m.translation.x, m.translation.y, yaw};
  return out.isFinite();
}

namespace {
constexpr int kPlanar[3] = {0, 1, 5};  // x, y, yaw rows of a 6x6 (x y z roll pitch yaw)
}

void toCovariance6(const Eigen::Matrix3d& c, boost::array<double, 36>& out) {
  out.fill(0.0);
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) out[kPlanar[r] * 6 + kPlanar[k]] = c(r, k);
}

Eigen::Matrix3d fromCovariance6(const boost::array<double, 36>& in) {
  Eigen::Matrix3d c;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) c(r, k) = in[kPlanar[r] * 6 + kPlanar[k]];
  return c;
}

nav_msgs::OccupancyGrid toOccupancyGrid(const LocalMap& m, const std::string& frame,
                                        const ros::Time& stamp) {
  nav_msgs::OccupancyGrid g;
  g.header.frame_id = frame;
  g.header.stamp = stamp;
  g.info.map_load_time = stamp;
  g.info.resolution = static_cast<float>(m.resolution());
  g.info.width = m.width();
  g.info.height = m.height();
  g.info.origin.position.x = m.geometry().origin_x;
  g.info.origin.position.y = m.geometry().origin_y;
  g.info.origin.orientation.w = 1.0;
  g.data.resize(static_cast<size_t>(m.width()) * m.height());
  for (size_t i = 0; i < g.data.size(); ++i) {
    const int idx = static_cast<int>(i);
    g.data[i] = m.observed(idx) ? static_cast<int8_t>(std::lround(100.0 * m.probability(idx))) : -1;
  }
  return g;
}

namespace {
/** What both grid conversions need of an OccupancyGrid: an axis-aligned origin, a positive
 * resolution, width * height cells. */
void checkGrid(const nav_msgs::OccupancyGrid& g) {
  const auto& q = g.info.origin.orientation;
  if (std::fabs(q.x) > 1e-6 || std::fabs(q.y) > 1e-6 || std::fabs(q.z) > 1e-6)
    throw std::invalid_argument("OccupancyGrid with a rotated origin is not supported");
  if (!(g.info.resolution > 0.0f))
    throw std::invalid_argument("OccupancyGrid resolution must be > 0");
  if (g.data.size() != static_cast<size_t>(g.info.width) * g.info.height)
    throw std::invalid_argument("OccupancyGrid data size " + std::to_string(g.data.size()) +
                                " != width*height " +
                                std::to_string(static_cast<size_t>(g.info.width) * g.info.height));
}
}  // namespace

GridMap toGridMap(const nav_msgs::OccupancyGrid& g) {
  checkGrid(g);
  GridMap m;
  m.resolution = g.info.resolution;
  m.origin_x = g.info.origin.position.x;
  m.origin_y = g.info.origin.position.y;
  m.width = static_cast<int>(g.info.width);
  m.height = static_cast<int>(g.info.height);
  m.occupancy.reserve(g.data.size());
  for (int8_t v : g.data) m.occupancy.push_back(v < 0 || v > 100 ? -1.0f : v / 100.0f);
  return m;
}

LocalMap::ConstPtr fromOccupancyGrid(const nav_msgs::OccupancyGrid& g,
                                     const LocalMapFeatureParams& p) {
  checkGrid(g);
  LocalMap::Geometry geom;
  geom.resolution = g.info.resolution;
  geom.width = static_cast<int>(g.info.width);
  geom.height = static_cast<int>(g.info.height);
  geom.origin_x = g.info.origin.position.x;
  geom.origin_y = g.info.origin.position.y;
  std::vector<float> lo(g.data.size());
  std::vector<uint8_t> obs(g.data.size());
  // Hit counts do not travel in an OccupancyGrid: a cell with any occupancy counts as hit
  // (static cells and "never hit" conflicts stay meaningful), min_hits is then moot.
  std::vector<uint16_t> hits(g.data.size());
  for (size_t i = 0; i < g.data.size(); ++i) {
    const int v = g.data[i];
    obs[i] = v >= 0;
    hits[i] = v > 0 ? 65535 : 0;
    const double pr = std::clamp(v < 0 ? 0.5 : v / 100.0, 0.01, 0.99);
    lo[i] = static_cast<float>(std::log(pr / (1.0 - pr)));
  }
  return LocalMap::build(geom, std::move(lo), std::move(hits), {}, std::move(obs), p);
}

ispace_mapshare::LocalMapData toLocalMapMsg(const LocalMap& m, const std::string& frame,
                                        const ros::Time& stamp, uint32_t scans) {
  ispace_mapshare::LocalMapData g;
  g.header.frame_id = frame;
  g.header.stamp = stamp;
  g.scans = scans;
  const auto& geo = m.geometry();
  g.resolution = geo.resolution;
  g.origin_x = geo.origin_x;
  g.origin_y = geo.origin_y;
  g.width = static_cast<uint32_t>(geo.width);
  g.height = static_cast<uint32_t>(geo.height);
  g.log_odds = m.logOddsData();
  g.hits = m.hitsData();
  g.centroid_x.reserve(m.centroidsData().size());
  g.centroid_y.reserve(m.centroidsData().size());
  for (const Point2& c : m.centroidsData()) {
    g.centroid_x.push_back(c.x);
    g.centroid_y.push_back(c.y);
  }
  g.observed = m.observedData();
  const LocalMapFeatureParams& f = m.featureParams();
  g.static_probability = f.static_probability;
  g.min_hits = f.min_hits;
  g.normal_radius = f.normal_radius;
  g.nearest_radius = f.nearest_radius;
  g.tie_tolerance = f.tie_tolerance;
  return g;
}

LocalMap::ConstPtr fromLocalMapMsg(const ispace_mapshare::LocalMapData& g) {
  const size_t n = static_cast<size_t>(g.width) * g.height;
  if (n == 0 || !(g.resolution > 0.0) || !std::isfinite(g.origin_x) || !std::isfinite(g.origin_y))
    throw std::invalid_argument("local map: empty grid or unusable resolution/origin");
  auto check = [n](size_t size, const char* field, bool may_be_empty) {
    if (size != n && !(may_be_empty && size == 0))
      throw std::invalid_argument(std::string("local map: ") + field + " has " +
                                  std::to_string(size) + " entries, width * height is " +
                                  std::to_string(n));
  };
  check(g.log_odds.size(), "log_odds", false);
  check(g.hits.size(), "hits", true);
  check(g.centroid_x.size(), "centroid_x", true);
  check(g.centroid_y.size(), "centroid_y", g.centroid_x.empty());
  check(g.observed.size(), "observed", true);
  LocalMap::Geometry geo;
  geo.resolution = g.resolution;
  geo.origin_x = g.origin_x;
  geo.origin_y = g.origin_y;
  geo.width = static_cast<int>(g.width);
  geo.height = static_cast<int>(g.height);
  std::vector<Point2> centroids(g.centroid_x.size());
  for (size_t k = 0; k < centroids.size(); ++k) centroids[k] = {g.centroid_x[k], g.centroid_y[k]};
  LocalMapFeatureParams f;
  f.static_probability = g.static_probability;
  f.min_hits = g.min_hits;
  f.normal_radius = g.normal_radius;
  f.nearest_radius = g.nearest_radius;
  f.tie_tolerance = g.tie_tolerance;
  return LocalMap::build(geo, g.log_odds, g.hits, std::move(centroids), g.observed, f);
}

bool termSensorFromMsg(const ispace_mapshare::SensorEstimate& m, LocalMap::ConstPtr map,
                       SharedSensor& out) {
  Pose2 p;
  if (!fromPoseMsg(m.term_pose, p) || !std::isfinite(m.term_confidence) ||
      !std::isfinite(m.monitoring_range))
    return false;
  out.id = m.id;
  out.pose = p;
  out.confidence = std::max(0.0, std::min(1.0, m.term_confidence));
  out.slope_term = m.term_slope;
  out.range = m.monitoring_range;
  out.map = std::move(map);
  return true;
}

void termSensorToMsg(const SharedSensor* s, double monitoring_range,
                     ispace_mapshare::SensorEstimate& m) {
  m.term_pose = toPoseMsg(s ? s->pose : Pose2{});
  m.term_confidence = s ? s->confidence : 0.0;
  m.term_slope = s && s->slope_term;
  m.monitoring_range = s ? s->range : monitoring_range;
}

}  // namespace ros_conv
}  // namespace ispace_mapshare
