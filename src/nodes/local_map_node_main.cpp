#include <ros/ros.h>

#include <cstdlib>

#include "ispace_mapshare/ros/local_map_node.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "local_map_node");
  ispace_mapshare::LocalMapNode node(ros::NodeHandle(), ros::NodeHandle("~"));
  if (!node.init()) return EXIT_FAILURE;
  ros::spin();
  return EXIT_SUCCESS;
}
