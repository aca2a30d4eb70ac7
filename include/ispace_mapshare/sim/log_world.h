/** \file
 * \brief Fixed sensors in a real building: the building's static structure taken from a real
 * recording (its scans at the corrected trajectory), fixed sensors mounted on its walls, and
 * their scans ray-cast at the recording's times with the robot's body in view. The robot keeps
 * its real scans; the sensors' truth is known (mapshare_simulate --from-log).
 */
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/io/trajectory_io.h"
#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/sim/world.h"

namespace ispace_mapshare {

/** \brief How the static structure is read from a recording's scans. */
struct LogOccupancyParams {
  double resolution = 0.05;  ///< cell size (m)
  double max_range = 30.0;   ///< returns beyond this are not used (m)
  /** A cell is structure when it was hit at least \a min_hits times and in at least
   * \a occupied_ratio of the beams that reached it (hit or passed through): a person who walked
   * by is passed through far more often than hit. */
  int min_hits = 2;
  double occupied_ratio = 0.35;
};

/** \brief Hit / pass counts of every cell from \a scans taken at \a laser_poses (map frame):
 * GridMap::occupancy = hits / (hits + passes), -1 where no beam reached. Throws
 * std::invalid_argument when the two lists differ in size or nothing is in range. */
GridMap occupancyFromScans(const std::vector<Pose2>& laser_poses,
                           const std::vector<LaserScan2D>& scans, const LogOccupancyParams& p,
                           std::vector<int>* hits = nullptr);

/** \brief occupancyFromScans()'s grid as map_server's trinary: 1 structure (LogOccupancyParams),
 * 0 known free (reached, and hit by fewer than 10 % of the beams that reached it), -1 unknown.
 * Throws std::invalid_argument when \a hits does not match the grid. */
GridMap structureMap(const GridMap& occupancy, const std::vector<int>& hits,
                     const LogOccupancyParams& p);

/** \brief Every structure cell (1) of \a structure (structureMap()) as a box in \a world (runs
 * of cells along a row merged). */
void addStructureCells(World2D& world, const GridMap& structure);

/** \brief Where the fixed sensors go when their poses are not given. */
struct WallMountParams {
  int sensors = 6;
  double wall_offset = 0.15;     ///< from the wall's surface into the room (m)
  double yaw_jitter_deg = 20.0;  ///< facing: the wall's normal, turned up to this either way
  double min_separation = 6.0;   ///< between two sensors (m)
  /** The robot's path must pass in the sensor's field of view, line of sight and monitoring
   * range for at least this long (m of path): a sensor the robot never visits is useless. */
  double min_path_in_view = 4.0;
  double monitoring_range = 5.0;
  /** Share of the sensor's beams that must return from the static structure. */
  double min_returns = 0.3;
};

/** \brief A sensor mounted on a wall: its pose and what kind of view it has. */
struct WallMount {
  Pose2 pose;
  double path_in_view = 0.0;  ///< m of the robot's path in view (WallMountParams)
  double returns = 0.0;       ///< share of beams that return from the static structure
  /** Smallest over largest eigenvalue of the translational information of its static view
   * (point-to-line normals of its returns): near 0 when it sees only parallel walls. */
  double view_conditioning = 0.0;
};

/** \brief The translational conditioning of a static scan taken at \a pose (map frame; see
 * WallMount::view_conditioning). */
double viewConditioning(const LaserScan2D& scan, const Pose2& pose);

/** \brief Mounts up to p.sensors sensors on walls of \a world, facing open space: candidates
 * along the walls of \a structure (structureMap(): structure cells beside known free ones),
 * tried in an order drawn from \a seed, each kept
 * when the robot's path (\a robot_path, base poses in the map frame) passes in its view long
 * enough, its static view returns enough and it is far enough from the sensors kept before.
 * Fewer than p.sensors when the building has no more such places. */
std::vector<WallMount> mountSensorsOnWalls(const World2D& world, const GridMap& structure,
                                           const std::vector<Pose2>& robot_path,
                                           const LaserSpec& laser, const WallMountParams& p,
                                           uint64_t seed);

/** \brief The robot's pose at \a t on a time-ordered trajectory: linear in position and yaw
 * between its samples, clamped at its ends. */
Pose2 interpolatePose(const std::vector<TimedPose>& traj, double t);

/** \brief The fixed sensors' scans from \a t0 to \a t1 (each at its laser.rate, stamped by its
 * own clock), with the robot's \a footprint at its pose on \a truth (base_link, map frame),
 * in time order. Deterministic per seed. Returns the number of scans. */
size_t simulateFixedSensors(const World2D& world, const std::vector<FixedSensorConfig>& sensors,
                            const std::vector<TimedPose>& truth, const RobotFootprint& footprint,
                            double t0, double t1, uint64_t seed,
                            const std::function<void(int sensor, const LaserScan2D&)>& sink);

}  // namespace ispace_mapshare
