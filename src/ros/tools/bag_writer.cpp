#include "ispace_mapshare/ros/tools/bag_writer.h"

#include <tf2_msgs/TFMessage.h>

#include "ispace_mapshare/ros/conversions.h"

namespace ispace_mapshare {

void writeTf(rosbag::Bag& bag, const std::string& topic, const ros::Time& stamp,
             const std::string& parent, const std::string& child, const Pose2& pose) {
  tf2_msgs::TFMessage m;
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform = ros_conv::toTransformMsg(pose);
  m.transforms.push_back(t);
  bag.write(topic, stamp, m);
}

}  // namespace ispace_mapshare
