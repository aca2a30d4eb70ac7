/** \file
 * \brief Writing the package's bag layout (the simulator and the importer).
 */
#pragma once

#include <rosbag/bag.h>

#include <string>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief One transform parent -> child as a tf2_msgs/TFMessage on \a topic at \a stamp; on
 * bag_layout::kTfStaticTopic latched (`rosbag play` re-latches it, as for a recorded bag). */
void writeTf(rosbag::Bag& bag, const std::string& topic, const ros::Time& stamp,
             const std::string& parent, const std::string& child, const Pose2& pose);

}  // namespace ispace_mapshare
