/** \file
 * \brief MRPT observation carrying, for one robot scan, the fixed sensors in range: each with its
 * current best pose, confidence and an immutable shared local map (features precomputed).
 */
#pragma once

#include <mrpt/obs/CObservation.h>
#include <mrpt/poses/CPose3D.h>
#include <mrpt/serialization/CSerializable.h>

#include <vector>

#include "ispace_mapshare/core/distributed_sensor_term.h"

namespace ispace_mapshare::mrpt_plugin {

/** \brief The distributed sensors seen from one robot pose. Appended to the RBPF's sensory frame
 * only while at least one sensor is in range; every other map type ignores it.
 *
 * Copies share the local maps (they are immutable), so particle copies stay cheap. */
class CObservationDistributedSensors : public mrpt::obs::CObservation {
  DEFINE_SERIALIZABLE(CObservationDistributedSensors, ispace_mapshare::mrpt_plugin)

 public:
  std::vector<SharedSensor> sensors;
  /** The robot scan as points in base_link (laser pose applied, max range cut). */
  std::vector<Point2> scan_in_base;
  /** Where the robot laser sits on base_link (informational, for getSensorPose). */
  mrpt::poses::CPose3D sensorPose;

  void getSensorPose(mrpt::poses::CPose3D& out) const override { out = sensorPose; }
  void setSensorPose(const mrpt::poses::CPose3D& p) override { sensorPose = p; }
  void getDescriptionAsText(std::ostream& o) const override;
};

}  // namespace ispace_mapshare::mrpt_plugin
