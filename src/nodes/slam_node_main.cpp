#include <ros/ros.h>

#include <cstdlib>

#include "ispace_mapshare/ros/slam_node.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "mapshare_slam_node");
  ispace_mapshare::SlamNode node(ros::NodeHandle(), ros::NodeHandle("~"));
  if (!node.init()) return EXIT_FAILURE;
  ros::spin();
  return EXIT_SUCCESS;
}
