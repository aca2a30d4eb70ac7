// Small hand-made scenes shared by the core tests and the core demo (not the scenario simulator:
// that is the Scenario core with its YAML worlds).
#pragma once

#include <random>
#include <vector>

#include "ispace_mapshare/core/local_map_builder.h"
#include "ispace_mapshare/core/world.h"

namespace ispace_mapshare {
namespace synthetic {

/** An 8 x 8 m L-shaped room with a pillar and a cabinet (asymmetric on purpose). */
World2D lShapedRoom();

/** A person walking in a straight line, at scan k of n. */
Circle walkingPerson(const Point2& from, const Point2& to, int k, int n, double radius = 0.2);

/** URG-04LX-like fixed sensor: 240 deg, 683 beams, 5.6 m. */
LaserSpec fixedSensorSpec();
/** UTM-30LX-like robot laser limited to the paper's 5 m: 270 deg, 1081 beams. */
LaserSpec robotLaserSpec();

/** Builds a local map from \a n scans of the sensor at \a sensor_pose (world), with an optional
 * person walking from \a a to \a b during the scans. */
LocalMap::ConstPtr buildLocalMap(const World2D& w, const Pose2& sensor_pose, int n, uint64_t seed,
                                 bool person, const Point2& a = {}, const Point2& b = {},
                                 const LocalMapBuilderParams& params = {});

/** One robot scan at \a robot_pose, as points in the world frame. */
std::vector<Point2> robotScanWorld(const World2D& w, const Pose2& robot_pose, std::mt19937_64& rng,
                                   const std::vector<Circle>* people = nullptr);

}  // namespace synthetic
}  // namespace ispace_mapshare
