#include <gtest/gtest.h>
#include <mrpt/config/CConfigFileMemory.h>
#include <mrpt/io/CMemoryStream.h>
#include <mrpt/maps/CMultiMetricMap.h>
#include <mrpt/maps/TMetricMapInitializer.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/serialization/CArchive.h>

#include <cmath>

#include "ispace_mapshare/core/local_map_builder.h"
#include "ispace_mapshare/sim/scenario.h"
#include "ispace_mapshare/slam/slam_engine.h"
#include "ispace_mapshare/plugin/CDistributedSensorsMap.h"
#include "ispace_mapshare/plugin/CObservationDistributedSensors.h"

using namespace ispace_mapshare;
using namespace ispace_mapshare::mrpt_plugin;

namespace {
const char* kIni = R"([MappingApplication]
occupancyGrid_count=1
distributedSensorsMap_count=1
[MappingApplication_occupancyGrid_00_creationOpts]
resolution=0.1
[MappingApplication_distributedSensorsMap_00_likelihoodOpts]
slope_sigma_deg=2.0
match_weight=10.0
decimation=1
scale=2.0
)";

// 10 x 10 cells of 1 m from (0, 0); static cells along row 5 (y in [5, 6)).
LocalMap::ConstPtr rowMap() {
  LocalMap::Geometry g;
  g.resolution = 1.0;
  g.width = g.height = 10;
  std::vector<float> lo(100, -3.0f);
  for (int i = 0; i < 10; ++i) lo[50 + i] = 3.0f;
  return LocalMap::build(g, lo, {}, {}, {});
}

CObservationDistributedSensors::Ptr handObservation() {
  ispace_mapshare_mrpt_plugin_register_classes();
  auto o = CObservationDistributedSensors::Create();
  SharedSensor s;
  s.id = 4;
  s.pose = {0, 0, 0};  // sensor frame = map frame
  s.confidence = 0.5;
  s.map = rowMap();
  s.slope_term = false;  // matched cells only: hand-computable
  o->sensors.push_back(s);
  // Robot at the origin: 3 points on the static row, 1 on a free cell (a conflict), 1 outside.
  o->scan_in_base = {{2.5, 5.5}, {3.5, 5.2}, {7.1, 5.9}, {4.5, 2.5}, {-3, -3}};
  return o;
}

mrpt::maps::CMultiMetricMap multiMapFromIni() {
  mrpt::config::CConfigFileMemory cfg(kIni);
  mrpt::maps::TSetOfMetricMapInitializers inits;
  inits.loadFromConfigFile(cfg, "MappingApplication");
  return mrpt::maps::CMultiMetricMap(inits);
}
}  // namespace

TEST(Plugin, MultiMapFromIniAddsTheHandComputedTerm) {
  ispace_mapshare_mrpt_plugin_register_classes();
  auto mm = multiMapFromIni();
  ASSERT_EQ(mm.maps.size(), 2u);
  ASSERT_TRUE(mm.mapByClass<CDistributedSensorsMap>());
  auto obs = handObservation();
  // Matched cells only: scale 2 * confidence 0.5 * match_weight 10 * 3 matched / 5 points = 6.
  const double ll = mm.computeObservationLikelihood(*obs, mrpt::poses::CPose3D());
  EXPECT_NEAR(ll, 6.0, 1e-9);
  // With the slope term: the far representative point (9.5, 5.5) has no scan point within
  // 1.5 m -> unmeasured (-2), and the point on a free cell is a conflict:
  // 2 * 0.5 * (-2 + 10 * (3 - 1) / 5) = 2.
  obs->sensors[0].slope_term = true;
  EXPECT_NEAR(mm.computeObservationLikelihood(*obs, mrpt::poses::CPose3D()), 2.0, 1e-9);
  obs->sensors[0].slope_term = false;
  // The robot one metre lower: the row is missed, the points land on free cells.
  const double ll2 = mm.computeObservationLikelihood(*obs, mrpt::poses::CPose3D(0, -1, 0, 0, 0, 0));
  EXPECT_LT(ll2, ll);
  // Any other observation: the plugin adds exactly 0.
  mrpt::obs::CObservation2DRangeScan scan;
  EXPECT_EQ(mm.mapByClass<CDistributedSensorsMap>()->computeObservationLikelihood(
                scan, mrpt::poses::CPose3D()),
            0.0);
  EXPECT_FALSE(mm.mapByClass<CDistributedSensorsMap>()->canComputeObservationLikelihood(scan));
}

TEST(Plugin, OptionsSurviveParticleCopies) {
  auto mm = multiMapFromIni();
  auto m = mm.mapByClass<CDistributedSensorsMap>();
  m->genericMapParams.enableObservationLikelihood = false;
  m->likelihoodOptions.match_weight = 7.0;
  m->likelihoodOptions.field_weight = 3.0;
  // CMultiMetricMap copies serialise and deserialise the whole map (as every RBPF resampling).
  mrpt::maps::CMultiMetricMap copy;
  copy = mm;
  auto c = copy.mapByClass<CDistributedSensorsMap>();
  ASSERT_TRUE(c);
  EXPECT_FALSE(c->genericMapParams.enableObservationLikelihood);
  EXPECT_EQ(c->likelihoodOptions.match_weight, 7.0);
  EXPECT_EQ(c->likelihoodOptions.scale, 2.0);
  EXPECT_EQ(c->likelihoodOptions.field_weight, 3.0);
  EXPECT_EQ(copy.computeObservationLikelihood(*handObservation(), mrpt::poses::CPose3D()), 0.0);
  c->genericMapParams.enableObservationLikelihood = true;
  mrpt::maps::CMultiMetricMap copy2(copy);
  EXPECT_TRUE(
      copy2.mapByClass<CDistributedSensorsMap>()->genericMapParams.enableObservationLikelihood);
}

TEST(Plugin, ObservationSerialisesWithItsLocalMap) {
  const auto obs = handObservation();
  mrpt::io::CMemoryStream buf;
  auto ar = mrpt::serialization::archiveFrom(buf);
  ar << *obs;
  buf.Seek(0);
  auto back = std::dynamic_pointer_cast<CObservationDistributedSensors>(ar.ReadObject());
  ASSERT_TRUE(back);
  ASSERT_EQ(back->sensors.size(), 1u);
  EXPECT_EQ(back->sensors[0].id, 4);
  EXPECT_EQ(back->sensors[0].confidence, 0.5);
  EXPECT_FALSE(back->sensors[0].slope_term);
  ASSERT_TRUE(back->sensors[0].map);
  EXPECT_EQ(back->sensors[0].map->staticCells().size(), 10u);
  EXPECT_EQ(back->scan_in_base.size(), 5u);
  const DistributedSensorTermParams p;
  EXPECT_DOUBLE_EQ(distributedSensorLogLikelihood(back->sensors, back->scan_in_base, {}, p),
                   distributedSensorLogLikelihood(obs->sensors, obs->scan_in_base, {}, p));
}

TEST(Plugin, ConfidenceFollowsTheCovariance) {
  Eigen::Matrix3d tight = Eigen::Vector3d(1e-4, 1e-4, 1e-5).asDiagonal();
  Eigen::Matrix3d loose = Eigen::Vector3d(1.0, 1.0, 0.03).asDiagonal();
  EXPECT_GT(sensorConfidence(tight, true), 0.6);
  EXPECT_LT(sensorConfidence(loose, true), 0.01);
  EXPECT_EQ(sensorConfidence(tight, false), 0.0);
  Eigen::Matrix3d nan = tight;
  nan(0, 0) = std::nan("");
  EXPECT_EQ(sensorConfidence(nan, true), 0.0);
}
