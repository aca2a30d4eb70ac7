/** \file
 * \brief mapshare_simulate: runs a scenario (or a random building) and writes the bag, the
 * sensors YAML and the ground truth next to it.
 */
#pragma once

namespace ispace_mapshare {

/** \brief The whole command line tool; returns the process exit code. */
int runSimulateTool(int argc, char** argv);

}  // namespace ispace_mapshare
