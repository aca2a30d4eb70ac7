#include "ispace_mapshare/ros/tools/simulate_tool.h"

int main(int argc, char** argv) { return ispace_mapshare::runSimulateTool(argc, argv); }
