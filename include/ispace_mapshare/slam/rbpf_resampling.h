/** \file
 * \brief The RBPF's resampling, done here rather than by MRPT 2.5.8's
 * CParticleFilterCapable::performResampling(), for two reasons measured on this machine:
 * - with its default particle count (0) MRPT 2.5.8 leaves every copy its parent's weight instead
 *   of equal weights (fixed upstream in commit 8c341ad5b, 2026), which squares the survivors'
 *   weights at each resampling;
 * - MRPT copies a particle's CMultiMetricMap by writing it to a memory stream and reading it back
 *   (10 % of a replay); cloning each map is the same copy at a fraction of the cost.
 */
#pragma once

#include <mrpt/bayes/CParticleFilter.h>
#include <mrpt/maps/CMultiMetricMapPDF.h>

namespace ispace_mapshare {

/** \brief A deep copy of a particle: its path, and each of its maps cloned (copy constructors).
 * What the maps' serialisation leaves out (a few insertion options, the likelihood cache) keeps
 * its value here, where MRPT's copy would reset it. */
mrpt::maps::CRBPFParticleData* copyParticle(const mrpt::maps::CRBPFParticleData& from);

/** \brief MRPT's resampling draw (CParticleFilterCapable::computeResampling with \a pf's method:
 * the same random numbers as performResampling), then every survivor with log-weight 0; the first
 * copy of a particle takes its data, the others copyParticle(), on \a threads (each copy its own,
 * the copied only read: the same particles for any number). */
void resampleParticles(mrpt::maps::CMultiMetricMapPDF& pdf,
                       const mrpt::bayes::CParticleFilter::TParticleFilterOptions& pf,
                       int threads = 1);

}  // namespace ispace_mapshare
