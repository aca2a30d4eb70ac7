#include "ispace_mapshare/ros/tools/bag_writer.h"

#include <ros/message_traits.h>
#include <tf2_msgs/TFMessage.h>

#include <boost/make_shared.hpp>

#include "ispace_mapshare/ros/bag_layout.h"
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
  if (topic != bag_layout::kTfStaticTopic) {
    bag.write(topic, stamp, m);
    return;
  }
  // /tf_static latched, as `rosbag record` stores a tf2_ros::StaticTransformBroadcaster's
  // connection: `rosbag play` latches it, so a node subscribing late (or whose connection is
  // not up within play's 0.2 s) still gets base_link -> laser. Unlatched, a live node that
  // missed this one message dropped every robot scan (no transform odom <- laser).
  auto header = boost::make_shared<ros::M_string>();
  (*header)["callerid"] = "/ispace_mapshare";
  (*header)["latching"] = "1";
  (*header)["topic"] = topic;
  (*header)["type"] = ros::message_traits::datatype(m);
  (*header)["md5sum"] = ros::message_traits::md5sum(m);
  (*header)["message_definition"] = ros::message_traits::definition(m);
  bag.write(topic, stamp, m, header);
}

}  // namespace ispace_mapshare
