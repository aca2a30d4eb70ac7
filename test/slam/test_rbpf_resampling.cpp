// The RBPF's resampling (rbpf_resampling.h): MRPT's draw, equal weights after it, and copies that
// are deep and keep every option of the maps.
#include <gtest/gtest.h>

#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/maps/CMultiMetricMapPDF.h>

#include <set>
#include <string>

#include "ispace_mapshare/slam/rbpf_resampling.h"

using namespace ispace_mapshare;
using mrpt::maps::COccupancyGridMap2D;

namespace {
mrpt::maps::CMultiMetricMapPDF makePdf(size_t n) {
  mrpt::bayes::CParticleFilter::TParticleFilterOptions pf;
  pf.sampleSize = static_cast<unsigned int>(n);
  mrpt::maps::TSetOfMetricMapInitializers inits;
  COccupancyGridMap2D::TMapDefinition def;
  def.resolution = 0.1f;
  // An option MRPT's serialised copy does not carry (it would come back as 0).
  def.insertionOpts.maxFreenessUpdateCertainty = 0.3f;
  inits.push_back(def);
  return mrpt::maps::CMultiMetricMapPDF(pf, inits, {});
}
COccupancyGridMap2D& grid(mrpt::maps::CMultiMetricMapPDF& pdf, size_t i) {
  return *pdf.m_particles[i].d->mapTillNow.mapByClass<COccupancyGridMap2D>();
}
}  // namespace

TEST(RbpfResampling, EqualWeightsAndDeepCopiesOfTheSurvivor) {
  for (int threads : {1, 3}) {  // the copies on the threads: each its own, the survivor read
    SCOPED_TRACE("threads " + std::to_string(threads));
    auto pdf = makePdf(4);
    ASSERT_EQ(pdf.m_particles.size(), 4u);
    // Particle 2 alone has weight: every particle becomes a copy of it.
    for (size_t i = 0; i < 4; ++i) {
      pdf.m_particles[i].log_w = i == 2 ? 0.0 : -200.0;
      grid(pdf, i).setCell(5, 5, 0.2f + 0.2f * static_cast<float>(i));
      pdf.m_particles[i].d->robotPath.assign(1, mrpt::math::TPose3D(double(i), 0, 0, 0, 0, 0));
    }
    const float survivor = grid(pdf, 2).getCell(5, 5);  // 0.6 as the grid's log-odds store it
    ASSERT_NE(survivor, grid(pdf, 1).getCell(5, 5));
    mrpt::bayes::CParticleFilter::TParticleFilterOptions pf;
    resampleParticles(pdf, pf, threads);
    ASSERT_EQ(pdf.m_particles.size(), 4u);
    std::set<const void*> maps;
    for (size_t i = 0; i < 4; ++i) {
      EXPECT_EQ(pdf.m_particles[i].log_w, 0.0) << i;  // MRPT 2.5.8 would leave -200 / 0 here
      EXPECT_EQ(grid(pdf, i).getCell(5, 5), survivor) << i;
      ASSERT_EQ(pdf.m_particles[i].d->robotPath.size(), 1u);
      EXPECT_EQ(pdf.m_particles[i].d->robotPath[0].x, 2.0);
      EXPECT_FLOAT_EQ(grid(pdf, i).insertionOptions.maxFreenessUpdateCertainty, 0.3f) << i;
      maps.insert(&grid(pdf, i));
    }
    EXPECT_EQ(maps.size(), 4u) << "copies share a map";
    // Deep: changing one copy leaves the others.
    grid(pdf, 1).setCell(5, 5, 0.9f);
    ASSERT_NE(grid(pdf, 1).getCell(5, 5), survivor);
    EXPECT_EQ(grid(pdf, 0).getCell(5, 5), survivor);
    EXPECT_EQ(grid(pdf, 3).getCell(5, 5), survivor);
  }
}

TEST(RbpfResampling, EqualWeightsKeepEveryParticleOnAverage) {
  // Equal weights in, every particle is drawn about once (multinomial over 200 particles).
  auto pdf = makePdf(200);
  for (size_t i = 0; i < pdf.m_particles.size(); ++i)
    pdf.m_particles[i].d->robotPath.assign(1, mrpt::math::TPose3D(double(i), 0, 0, 0, 0, 0));
  resampleParticles(pdf, {});
  std::set<double> distinct;
  for (const auto& p : pdf.m_particles) distinct.insert(p.d->robotPath[0].x);
  // E[distinct] = 200 (1 - 1/e) = 126; far from all the same and from a failed draw.
  EXPECT_GT(distinct.size(), 100u);
  EXPECT_LT(distinct.size(), 150u);
}
