/** \file
 * \brief mapshare_eval: scores a TUM trajectory against a TUM ground truth (ATE unaligned and
 * SE(2)-aligned, the relations metric on relations drawn from the truth) or against a relations
 * file (the published benchmarks' relations, Kuemmerle et al. 2009).
 */
#pragma once

namespace ispace_mapshare {

/** \brief The whole command line tool; returns the process exit code. */
int runEvalTool(int argc, char** argv);

}  // namespace ispace_mapshare
