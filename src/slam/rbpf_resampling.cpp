#include "ispace_mapshare/slam/rbpf_resampling.h"

#include <mrpt/bayes/CParticleFilterCapable.h>

#include <algorithm>
#include <vector>

#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {

mrpt::maps::CRBPFParticleData* copyParticle(const mrpt::maps::CRBPFParticleData& from) {
  auto* to = new mrpt::maps::CRBPFParticleData();
  to->robotPath = from.robotPath;
  for (const auto& m : from.mapTillNow.maps)
    to->mapTillNow.maps.push_back(
        std::dynamic_pointer_cast<mrpt::maps::CMetricMap>(m->duplicateGetSmartPtr()));
  return to;
}

void resampleParticles(mrpt::maps::CMultiMetricMapPDF& pdf,
                       const mrpt::bayes::CParticleFilter::TParticleFilterOptions& pf,
                       int threads) {
  const size_t n = pdf.m_particles.size();
  std::vector<double> log_w(n);
  for (size_t i = 0; i < n; ++i) log_w[i] = pdf.m_particles[i].log_w;
  std::vector<size_t> idx;  // MRPT's draw, as performResampling makes it
  mrpt::bayes::CParticleFilterCapable::computeResampling(pf.resamplingMethod, log_w, idx, n);
  std::sort(idx.begin(), idx.end());
  decltype(pdf.m_particles) parts(n);
  std::vector<long> first_copy(n, -1);  // per old particle, where it went first
  std::vector<size_t> copies;            // the others: copies of their first
  for (size_t i = 0; i < n; ++i) {
    const size_t from = idx[i];
    // Equal weights after the draw. MRPT 2.5.8's performResampling() with its default count (0)
    // leaves every copy its parent's weight (fixed upstream in 8c341ad5b, 2026).
    parts[i].log_w = 0.0;
    if (first_copy[from] < 0) {
      parts[i].d = std::move(pdf.m_particles[from].d);
      first_copy[from] = static_cast<long>(i);
    } else {
      copies.push_back(i);
    }
  }
  parallelFor(copies.size(), threads, [&](size_t k, int) {
    const size_t i = copies[k];
    parts[i].d.reset(copyParticle(*parts[static_cast<size_t>(first_copy[idx[i]])].d));
  });
  pdf.m_particles = std::move(parts);
}

}  // namespace ispace_mapshare
