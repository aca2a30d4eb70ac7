#include "ispace_mapshare/slam/slam_engine.h"

#include <mrpt/config/CConfigFile.h>
#include <mrpt/maps/CMultiMetricMap.h>
#include <mrpt/maps/COccupancyGridMap2D.h>
#include <mrpt/obs/CActionCollection.h>
#include <mrpt/obs/CActionRobotMovement2D.h>
#include <mrpt/obs/CObservation2DRangeScan.h>
#include <mrpt/obs/CSensoryFrame.h>
#include <mrpt/poses/CPose2D.h>
#include <mrpt/poses/CPose3D.h>
#include <mrpt/random/RandomGenerators.h>
#include <mrpt/slam/CMetricMapBuilderRBPF.h>

#include <cmath>

#include "ispace_mapshare/slam/mrpt_map_registry.h"
#include "ispace_mapshare/plugin/CDistributedSensorsMap.h"
#include "ispace_mapshare/plugin/CObservationDistributedSensors.h"

namespace ispace_mapshare {

using mrpt::slam::CMetricMapBuilderRBPF;

struct SlamEngine::Impl {
  std::unique_ptr<CMetricMapBuilderRBPF> rbpf;
  mrpt::obs::CActionRobotMovement2D::TMotionModelOptions motion;
  size_t pathSize() const { return rbpf->mapPDF.m_particles.front().d->robotPath.size(); }
};

namespace {
Pose2 toPose2(const mrpt::math::TPose3D& p) { return {p.x, p.y, p.yaw}; }
}  // namespace

SlamEngine::SlamEngine(const SlamEngineParams& p) : impl_(new Impl), p_(p) {
  ispace_mapshare_mrpt_plugin_register_classes();
  checkRequestedMapTypes(p_.ini_file);  // throws MapTypeError naming the unregistered type
  for (const auto& name : requestedMapTypes(p_.ini_file))
    has_plugin_map_ = has_plugin_map_ || name == "distributedSensorsMap" ||
                      name == "ispace_mapshare::mrpt_plugin::CDistributedSensorsMap";

  mrpt::config::CConfigFile ini(p_.ini_file);
  CMetricMapBuilderRBPF::TConstructionOptions opts;
  opts.loadFromConfigFile(ini, "MappingApplication");
  if (p_.particles > 0) opts.PF_options.sampleSize = static_cast<unsigned int>(p_.particles);
  for (auto& def : opts.mapsInitializers) {
    if (auto* d = dynamic_cast<mrpt_plugin::CDistributedSensorsMap::TMapDefinition*>(def.get()))
      d->likelihoodOpts.scale *= p_.term_scale;
  }
  auto& g = impl_->motion.gaussianModel;
  impl_->motion.modelSelection = mrpt::obs::CActionRobotMovement2D::mmGaussian;
  g.a1 = ini.read_double("MotionModel", "a1", 0.05);
  g.a2 = ini.read_double("MotionModel", "a2", 0.001);
  g.a3 = ini.read_double("MotionModel", "a3", 0.05);
  g.a4 = ini.read_double("MotionModel", "a4", 0.05);
  g.minStdXY = ini.read_double("MotionModel", "minStdXY", 0.01);
  g.minStdPHI = deg2rad(ini.read_double("MotionModel", "minStdPHI_deg", 0.5));

  mrpt::random::getRandomGenerator().randomize(static_cast<uint32_t>(p_.seed));
  impl_->rbpf = std::make_unique<CMetricMapBuilderRBPF>(opts);
  impl_->rbpf->setVerbosityLevel(mrpt::system::LVL_ERROR);
  impl_->rbpf->initialize();
}

SlamEngine::~SlamEngine() = default;

bool SlamEngine::processScan(const LaserScan2D& scan, const Pose2& odom, const Pose2& laser_on_base,
                             const std::vector<SharedSensor>& sensors) {
  using namespace mrpt::obs;
  if (validateScan(scan) != ScanError::kOk) return false;
  if (!odom.isFinite() || !laser_on_base.isFinite()) return false;
  const Pose2 delta = have_odom_ ? last_odom_.inverse().compose(odom) : Pose2{};
  if (!have_odom_) kf_odom_.push_back(odom);  // path[0] is the start pose
  have_odom_ = true;
  last_odom_ = odom;

  CActionCollection acts;
  CActionRobotMovement2D act;
  act.computeFromOdometry(mrpt::poses::CPose2D(delta.x, delta.y, delta.yaw), impl_->motion);
  act.timestamp = mrpt::Clock::fromDouble(scan.stamp);
  acts.insert(act);

  // The scan, re-centred: MRPT spreads beams symmetrically over the aperture around the
  // sensor's x axis, so an asymmetric scan's centre goes into the sensor pose.
  auto obs = CObservation2DRangeScan::Create();
  const double centre = 0.5 * (scan.angle_min + scan.angle_max);
  const size_t n = scan.ranges.size();
  obs->aperture = static_cast<float>(std::fabs(scan.angle_increment) * (n - 1));
  obs->rightToLeft = scan.angle_increment > 0;
  obs->maxRange = static_cast<float>(std::min(scan.range_max, p_.robot_max_range));
  obs->sensorPose =
      mrpt::poses::CPose3D(laser_on_base.x, laser_on_base.y, 0.0, laser_on_base.yaw + centre, 0, 0);
  obs->timestamp = act.timestamp;
  obs->sensorLabel = "LASER";
  obs->resizeScan(n);
  for (size_t i = 0; i < n; ++i) {
    const float r = scan.ranges[i];
    const bool ok = std::isfinite(r) && r >= scan.range_min && r <= obs->maxRange;
    obs->setScanRange(i, ok ? r : obs->maxRange);
    obs->setScanRangeValidity(i, ok);
  }
  CSensoryFrame sf;
  sf.insert(obs);
  if (has_plugin_map_ && p_.distributed_sensor_term && !sensors.empty()) {
    auto d = mrpt_plugin::CObservationDistributedSensors::Create();
    d->timestamp = act.timestamp;
    d->sensorLabel = "DISTRIBUTED_SENSORS";
    d->sensorPose = obs->sensorPose;
    d->sensors = sensors;
    d->scan_in_base = scanToPoints(scan, laser_on_base, p_.robot_max_range);
    sf.insert(d);
  }
  const size_t before = impl_->pathSize();
  impl_->rbpf->processActionObservation(acts, sf);
  const size_t after = impl_->pathSize();
  const bool ran = after > before;
  if (ran) {
    for (size_t k = before; k < after; ++k) kf_odom_.push_back(odom);
    ++keyframes_;
  }
  scans_.push_back({scan.stamp, odom, static_cast<int>(after) - 1});
  return ran;
}

size_t SlamEngine::bestParticle() const {
  const auto& parts = impl_->rbpf->mapPDF.m_particles;
  size_t best = 0;
  for (size_t i = 1; i < parts.size(); ++i)
    if (parts[i].log_w > parts[best].log_w) best = i;
  return best;
}

Pose2 SlamEngine::currentPose() const {
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  const Pose2 kf = toPose2(path.back());
  if (!have_odom_) return kf;
  return kf.compose(kf_odom_.back().inverse().compose(last_odom_));
}

Pose2 SlamEngine::mapToOdom() const {
  return have_odom_ ? currentPose().compose(last_odom_.inverse()) : Pose2{};
}

std::vector<Pose2> SlamEngine::particlePoses() const {
  std::vector<Pose2> out;
  const Pose2 rel = have_odom_ ? kf_odom_.back().inverse().compose(last_odom_) : Pose2{};
  for (const auto& pt : impl_->rbpf->mapPDF.m_particles)
    out.push_back(toPose2(pt.d->robotPath.back()).compose(rel));
  return out;
}

Eigen::Matrix3d SlamEngine::poseCovariance() const {
  const auto& parts = impl_->rbpf->mapPDF.m_particles;
  double mx = std::numeric_limits<double>::lowest();
  for (const auto& pt : parts) mx = std::max(mx, pt.log_w);
  std::vector<double> w(parts.size());
  for (size_t i = 0; i < parts.size(); ++i) w[i] = std::exp(parts[i].log_w - mx);
  Eigen::Matrix3d C;
  weightedPoseMean(particlePoses(), w, &C);
  return C;
}

GridMap SlamEngine::map() const {
  GridMap out;
  const auto* mm = impl_->rbpf->getCurrentlyBuiltMetricMap();
  if (!mm) return out;
  const auto grid = mm->mapByClass<mrpt::maps::COccupancyGridMap2D>();
  if (!grid) return out;
  out.resolution = grid->getResolution();
  out.origin_x = grid->getXMin();
  out.origin_y = grid->getYMin();
  out.width = static_cast<int>(grid->getSizeX());
  out.height = static_cast<int>(grid->getSizeY());
  out.occupancy.resize(static_cast<size_t>(out.width) * out.height);
  for (int j = 0; j < out.height; ++j)
    for (int i = 0; i < out.width; ++i) {
      const float pr = 1.0f - grid->getCell(i, j);  // MRPT stores p(free)
      out.occupancy[static_cast<size_t>(j) * out.width + i] =
          std::fabs(pr - 0.5f) < 1e-3f ? -1.0f : pr;
    }
  return out;
}

std::vector<std::pair<double, Pose2>> SlamEngine::trajectory() const {
  std::vector<std::pair<double, Pose2>> out;
  const auto& path = impl_->rbpf->mapPDF.m_particles[bestParticle()].d->robotPath;
  for (const auto& r : scans_) {
    if (r.keyframe < 0 || static_cast<size_t>(r.keyframe) >= path.size()) continue;
    const Pose2 kf = toPose2(path[r.keyframe]);
    out.emplace_back(r.stamp, kf.compose(kf_odom_[r.keyframe].inverse().compose(r.odom)));
  }
  return out;
}

}  // namespace ispace_mapshare
