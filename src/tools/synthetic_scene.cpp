#include "synthetic_scene.h"

namespace ispace_mapshare {
namespace synthetic {

World2D lShapedRoom() {
  World2D w;
  w.addPolyline({{0, 0}, {8, 0}, {8, 4}, {4, 4}, {4, 8}, {0, 8}}, true);
  w.addCircle({2.0, 2.0}, 0.2);
  w.addBox(6.5, 1.0, 0.8, 0.5, 0.3);
  return w;
}

Circle walkingPerson(const Point2& a, const Point2& b, int k, int n, double radius) {
  const double t = n > 1 ? static_cast<double>(k) / (n - 1) : 0.0;
  return {{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)}, radius};
}

LaserSpec fixedSensorSpec() {
  LaserSpec s;
  s.fov = deg2rad(240.0);
  s.beams = 683;
  s.range_min = 0.02;
  s.range_max = 5.6;
  s.noise_sigma = 0.01;
  return s;
}

LaserSpec robotLaserSpec() {
  LaserSpec s;
  s.fov = deg2rad(270.0);
  s.beams = 1081;
  s.range_min = 0.02;
  s.range_max = 5.0;
  s.noise_sigma = 0.01;
  return s;
}

LocalMap::ConstPtr buildLocalMap(const World2D& w, const Pose2& sensor_pose, int n, uint64_t seed,
                                 bool person, const Point2& a, const Point2& b,
                                 const LocalMapBuilderParams& params) {
  LocalMapBuilder builder(params);
  std::mt19937_64 rng(seed);
  const LaserSpec spec = fixedSensorSpec();
  for (int k = 0; k < n; ++k) {
    std::vector<Circle> people;
    if (person) people.push_back(walkingPerson(a, b, k, n));
    builder.insertScan(simulateScan(w, sensor_pose, spec, &rng, 0.1 * k, &people));
  }
  return builder.build();
}

std::vector<Point2> robotScanWorld(const World2D& w, const Pose2& robot_pose, std::mt19937_64& rng,
                                   const std::vector<Circle>* people) {
  const LaserScan2D s = simulateScan(w, robot_pose, robotLaserSpec(), &rng, 0.0, people);
  return scanToPoints(s, robot_pose);
}

}  // namespace synthetic
}  // namespace ispace_mapshare
