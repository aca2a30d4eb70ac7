#include <mrpt/config/CConfigFileBase.h>
#include <mrpt/core/initializer.h>
#include <mrpt/opengl/CSetOfObjects.h>
#include <mrpt/rtti/CObject.h>
#include <mrpt/serialization/CArchive.h>

#include <fstream>
#include <mutex>
#include <sstream>

#include "ispace_mapshare/plugin/CDistributedSensorsMap.h"
#include "ispace_mapshare/plugin/CObservationDistributedSensors.h"

using namespace ispace_mapshare;
using namespace ispace_mapshare::mrpt_plugin;

// ================================ Observation ================================
IMPLEMENTS_SERIALIZABLE(CObservationDistributedSensors, CObservation, ispace_mapshare::mrpt_plugin)

namespace {

template <typename T>
void writeVec(mrpt::serialization::CArchive& out, const std::vector<T>& v) {
  out.WriteAs<uint32_t>(v.size());
  if (!v.empty()) out.WriteBufferFixEndianness(v.data(), v.size());
}
template <typename T>
void readVec(mrpt::serialization::CArchive& in, std::vector<T>& v) {
  const uint32_t n = in.ReadAs<uint32_t>();
  v.resize(n);
  if (n) in.ReadBufferFixEndianness(v.data(), n);
}

void writePoints(mrpt::serialization::CArchive& out, const std::vector<Point2>& v) {
  out.WriteAs<uint32_t>(v.size());
  for (const auto& p : v) out << p.x << p.y;
}
void readPoints(mrpt::serialization::CArchive& in, std::vector<Point2>& v) {
  v.resize(in.ReadAs<uint32_t>());
  for (auto& p : v) in >> p.x >> p.y;
}

void writeMap(mrpt::serialization::CArchive& out, const LocalMap& m) {
  const auto& g = m.geometry();
  const auto& f = m.featureParams();
  out << g.resolution << g.origin_x << g.origin_y << static_cast<int32_t>(g.width)
      << static_cast<int32_t>(g.height);
  out << f.static_probability << static_cast<int32_t>(f.min_hits) << f.normal_radius
      << f.nearest_radius << f.tie_tolerance;
  writeVec(out, m.logOddsData());
  writeVec(out, m.hitsData());
  writePoints(out, m.centroidsData());
  writeVec(out, m.observedData());
}

LocalMap::ConstPtr readMap(mrpt::serialization::CArchive& in) {
  LocalMap::Geometry g;
  LocalMapFeatureParams f;
  int32_t w, h, min_hits;
  in >> g.resolution >> g.origin_x >> g.origin_y >> w >> h;
  in >> f.static_probability >> min_hits >> f.normal_radius >> f.nearest_radius >> f.tie_tolerance;
  g.width = w;
  g.height = h;
  f.min_hits = min_hits;
  std::vector<float> lo;
  std::vector<uint16_t> hits;
  std::vector<Point2> centroids;
  std::vector<uint8_t> observed;
  readVec(in, lo);
  readVec(in, hits);
  readPoints(in, centroids);
  readVec(in, observed);
  return LocalMap::build(g, std::move(lo), std::move(hits), std::move(centroids),
                         std::move(observed), f);
}

}  // namespace

uint8_t CObservationDistributedSensors::serializeGetVersion() const { return 0; }

void CObservationDistributedSensors::serializeTo(mrpt::serialization::CArchive& out) const {
  out << timestamp << sensorLabel << sensorPose;
  out.WriteAs<uint32_t>(sensors.size());
  for (const auto& s : sensors) {
    out << static_cast<int32_t>(s.id) << s.pose.x << s.pose.y << s.pose.yaw << s.confidence
        << s.slope_term;
    out << static_cast<bool>(s.map);
    if (s.map) writeMap(out, *s.map);
  }
  writePoints(out, scan_in_base);
}

void CObservationDistributedSensors::serializeFrom(mrpt::serialization::CArchive& in,
                                                   uint8_t version) {
  if (version != 0) MRPT_THROW_UNKNOWN_SERIALIZATION_VERSION(version);
  in >> timestamp >> sensorLabel >> sensorPose;
  sensors.resize(in.ReadAs<uint32_t>());
  for (auto& s : sensors) {
    int32_t id;
    bool has_map;
    in >> id >> s.pose.x >> s.pose.y >> s.pose.yaw >> s.confidence >> s.slope_term >> has_map;
    s.id = id;
    s.map = has_map ? readMap(in) : nullptr;
  }
  readPoints(in, scan_in_base);
}

void CObservationDistributedSensors::getDescriptionAsText(std::ostream& o) const {
  CObservation::getDescriptionAsText(o);
  o << "Distributed sensors in range: " << sensors.size()
    << ", robot scan points: " << scan_in_base.size() << "\n";
  for (const auto& s : sensors)
    o << "  sensor " << s.id << ": pose (" << s.pose.x << ", " << s.pose.y << ", "
      << rad2deg(s.pose.yaw) << " deg), confidence " << s.confidence << ", static cells "
      << (s.map ? s.map->staticCells().size() : 0) << "\n";
}

// ================================ Map type ===================================
MAP_DEFINITION_REGISTER(
    "ispace_mapshare::mrpt_plugin::CDistributedSensorsMap,distributedSensorsMap",
    ispace_mapshare::mrpt_plugin::CDistributedSensorsMap)

CDistributedSensorsMap::TMapDefinition::TMapDefinition() = default;

void CDistributedSensorsMap::TMapDefinition::loadFromConfigFile_map_specific(
    const mrpt::config::CConfigFileBase& source, const std::string& prefix) {
  likelihoodOpts.loadFromConfigFile(source, prefix + "_likelihoodOpts");
}

void CDistributedSensorsMap::TMapDefinition::dumpToTextStream_map_specific(
    std::ostream& out) const {
  likelihoodOpts.dumpToTextStream(out);
}

mrpt::maps::CMetricMap* CDistributedSensorsMap::internal_CreateFromMapDefinition(
    const mrpt::maps::TMetricMapInitializer& def_) {
  const auto& def = dynamic_cast<const CDistributedSensorsMap::TMapDefinition&>(def_);
  auto* m = new CDistributedSensorsMap();
  m->likelihoodOptions = def.likelihoodOpts;
  return m;
}

IMPLEMENTS_SERIALIZABLE(CDistributedSensorsMap, CMetricMap, ispace_mapshare::mrpt_plugin)

void CDistributedSensorsMap::TLikelihoodOptions::loadFromConfigFile(
    const mrpt::config::CConfigFileBase& s, const std::string& sec) {
  slope_sigma_deg = s.read_double(sec, "slope_sigma_deg", slope_sigma_deg);
  match_weight = s.read_double(sec, "match_weight", match_weight);
  slope_miss_loglik = s.read_double(sec, "slope_miss_loglik", slope_miss_loglik);
  decimation = s.read_int(sec, "decimation", decimation);
  scale = s.read_double(sec, "scale", scale);
  field_weight = s.read_double(sec, "field_weight", field_weight);
  field_sigma = s.read_double(sec, "field_sigma", field_sigma);
  if (!(field_weight >= 0.0) || !(field_sigma > 0.0))
    THROW_EXCEPTION_FMT("[%s] field_weight=%f must be >= 0 and field_sigma=%f > 0", sec.c_str(), field_weight, field_sigma);
  if (!(slope_sigma_deg > 0.0))
    THROW_EXCEPTION_FMT("[%s] slope_sigma_deg=%f must be > 0", sec.c_str(), slope_sigma_deg);
  if (decimation < 1)
    THROW_EXCEPTION_FMT("[%s] decimation=%d must be >= 1", sec.c_str(), decimation);
  if (!(scale >= 0.0)) THROW_EXCEPTION_FMT("[%s] scale=%f must be >= 0", sec.c_str(), scale);
}

void CDistributedSensorsMap::TLikelihoodOptions::saveToConfigFile(mrpt::config::CConfigFileBase& t,
                                                                  const std::string& sec) const {
  t.write(sec, "slope_sigma_deg", slope_sigma_deg);
  t.write(sec, "match_weight", match_weight);
  t.write(sec, "slope_miss_loglik", slope_miss_loglik);
  t.write(sec, "decimation", decimation);
  t.write(sec, "scale", scale);
  t.write(sec, "field_weight", field_weight);
  t.write(sec, "field_sigma", field_sigma);
}

DistributedSensorTermParams CDistributedSensorsMap::TLikelihoodOptions::toTermParams() const {
  DistributedSensorTermParams p;
  p.comparison.slope_sigma = deg2rad(slope_sigma_deg);
  p.comparison.match_weight = match_weight;
  p.comparison.slope_miss_loglik = slope_miss_loglik;
  p.decimation = decimation;
  p.field_weight = field_weight;
  p.field_sigma = field_sigma;
  return p;
}

uint8_t CDistributedSensorsMap::serializeGetVersion() const { return 1; }

void CDistributedSensorsMap::serializeTo(mrpt::serialization::CArchive& out) const {
  // genericMapParams must travel: particle copies are serialised, and without it
  // enableObservationLikelihood would reset after the first resampling.
  out << genericMapParams;
  const auto& o = likelihoodOptions;
  out << o.slope_sigma_deg << o.match_weight << o.slope_miss_loglik
      << static_cast<int32_t>(o.decimation) << o.scale;
  out << o.field_weight << o.field_sigma;  // v1
}

void CDistributedSensorsMap::serializeFrom(mrpt::serialization::CArchive& in, uint8_t version) {
  if (version > 1) MRPT_THROW_UNKNOWN_SERIALIZATION_VERSION(version);
  in >> genericMapParams;
  auto& o = likelihoodOptions;
  int32_t dec;
  in >> o.slope_sigma_deg >> o.match_weight >> o.slope_miss_loglik >> dec >> o.scale;
  o.decimation = dec;
  if (version >= 1) in >> o.field_weight >> o.field_sigma;
}

bool CDistributedSensorsMap::internal_canComputeObservationLikelihood(
    const mrpt::obs::CObservation& obs) const {
  return IS_CLASS(obs, CObservationDistributedSensors);
}

double CDistributedSensorsMap::internal_computeObservationLikelihood(
    const mrpt::obs::CObservation& obs, const mrpt::poses::CPose3D& takenFrom) const {
  if (!IS_CLASS(obs, CObservationDistributedSensors) || likelihoodOptions.scale == 0.0) return 0.0;
  const auto& o = static_cast<const CObservationDistributedSensors&>(obs);
  const Pose2 robot{takenFrom.x(), takenFrom.y(), takenFrom.yaw()};
  return likelihoodOptions.scale * distributedSensorLogLikelihood(o.sensors, o.scan_in_base, robot,
                                                                  likelihoodOptions.toTermParams());
}

void CDistributedSensorsMap::saveMetricMapRepresentationToFile(const std::string& prefix) const {
  std::ofstream f(prefix + "_distributed_sensors.txt");
  f << asString() << "\n";
}

void CDistributedSensorsMap::getVisualizationInto(mrpt::opengl::CSetOfObjects&) const {}

std::string CDistributedSensorsMap::asString() const {
  std::ostringstream s;
  s << "CDistributedSensorsMap (ispace_mapshare): slope_sigma_deg="
    << likelihoodOptions.slope_sigma_deg << " match_weight=" << likelihoodOptions.match_weight
    << " scale=" << likelihoodOptions.scale;
  return s.str();
}

// ============================== Registration =================================
extern "C" void ispace_mapshare_mrpt_plugin_register_classes() {
  static std::once_flag once;
  std::call_once(once, [] {
    mrpt::rtti::registerClass(CLASS_ID(CObservationDistributedSensors));
    mrpt::rtti::registerClass(CLASS_ID(CDistributedSensorsMap));
  });
}

MRPT_INITIALIZER(ispace_mapshare_mrpt_plugin_init) {
  ispace_mapshare_mrpt_plugin_register_classes();
}
