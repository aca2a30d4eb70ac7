#include "ispace_mapshare/ros/tools/eval_tool.h"

int main(int argc, char** argv) { return ispace_mapshare::runEvalTool(argc, argv); }
