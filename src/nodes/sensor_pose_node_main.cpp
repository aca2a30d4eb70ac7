#include <ros/ros.h>

#include <cstdlib>

#include "ispace_mapshare/ros/sensor_pose_node.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "sensor_pose_node");
  ispace_mapshare::SensorPoseNode node(ros::NodeHandle(), ros::NodeHandle("~"));
  if (!node.init()) return EXIT_FAILURE;
  ros::spin();
  return EXIT_SUCCESS;
}
