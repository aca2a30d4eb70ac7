#include "ispace_mapshare/ros/tools/replay_tool.h"

int main(int argc, char** argv) { return ispace_mapshare::runReplayTool(argc, argv); }
