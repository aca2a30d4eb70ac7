#include "ispace_mapshare/ros/tools/import_tool.h"

int main(int argc, char** argv) { return ispace_mapshare::runImportTool(argc, argv); }
