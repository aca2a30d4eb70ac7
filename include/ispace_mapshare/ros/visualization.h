/** \file
 * \brief Every rviz marker of the package, in one place (as slam_toolbox's visualization utils).
 */
#pragma once

#include <std_msgs/Header.h>
#include <visualization_msgs/Marker.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {
namespace viz {

/** \brief A circle of \a range around \a pose (the sensor's monitoring area), blue. */
visualization_msgs::Marker monitoringRange(const std_msgs::Header& h, int id, const Pose2& pose,
                                           double range);
/** \brief The 3-sigma ellipse of a pose covariance's x-y block (LINE_STRIP), orange; red when
 * \a untrusted (unobservable or inconsistent). A degenerate covariance (a direction the view does
 * not constrain) is drawn capped at \a max_axis metres. */
visualization_msgs::Marker covarianceEllipse(const std_msgs::Header& h, int id, const Pose2& pose,
                                             const Eigen::Matrix3d& cov, bool untrusted,
                                             double max_axis = 3.0);
/** \brief The sensor's frame name and state above it. */
visualization_msgs::Marker label(const std_msgs::Header& h, int id, const Pose2& pose,
                                 const std::string& text);
/** \brief The local-map cells that the robot scan matched (blue cubes) at the sensor pose. */
visualization_msgs::Marker matchedCells(const std_msgs::Header& h, int id, const Pose2& pose,
                                        const LocalMap& map, const std::vector<int>& cells);
/** \brief The global search's candidate poses for one sensor (magenta arrows, 0.5 m): the modes
 * its filter was restarted on while mapping, or the two modes of an `ambiguous` sensor. No pose:
 * a DELETE of the sensor's marker (rviz flags empty lists). */
visualization_msgs::Marker candidatePoses(const std_msgs::Header& h, int id,
                                          const std::vector<Pose2>& poses);
/** \brief The robot scan of the last comparison (red points), map frame. */
visualization_msgs::Marker robotScan(const std_msgs::Header& h,
                                     const std::vector<Point2>& points_in_map);

}  // namespace viz
}  // namespace ispace_mapshare
