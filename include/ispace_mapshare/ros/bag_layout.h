/** \file
 * \brief Topic and frame names of the bag layout shared by the simulator, the nodes and the
 * replay (the same as a real Pioneer + Hokuyo recording).
 */
#pragma once

#include <string>

namespace ispace_mapshare {
namespace bag_layout {

constexpr const char* kScanTopic = "/scan";
constexpr const char* kTfTopic = "/tf";
constexpr const char* kTfStaticTopic = "/tf_static";
constexpr const char* kGroundTruthTopic = "/ground_truth/pose";
constexpr const char* kMapFrame = "map";
constexpr const char* kOdomFrame = "odom";
constexpr const char* kBaseFrame = "base_link";
constexpr const char* kLaserFrame = "laser";

}  // namespace bag_layout
}  // namespace ispace_mapshare
