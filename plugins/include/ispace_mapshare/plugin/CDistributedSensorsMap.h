/** \file
 * \brief MRPT metric map type that adds the distributed-sensor likelihood term (paper Fig. 5(2))
 * to every RBPF particle's weight. Add it to the RBPF's multi-map with
 * `distributedSensorsMap_count=1` in the ini's [MappingApplication] section.
 *
 * The map is stateless (options only): MRPT copies particle maps by serialising them, so all
 * data travels in CObservationDistributedSensors. Its likelihood is 0 for every other
 * observation type, and it never inserts anything.
 */
#pragma once

#include <mrpt/config/CLoadableOptions.h>
#include <mrpt/maps/CMetricMap.h>

#include "ispace_mapshare/core/distributed_sensor_term.h"

namespace ispace_mapshare::mrpt_plugin {

class CDistributedSensorsMap : public mrpt::maps::CMetricMap {
  DEFINE_SERIALIZABLE(CDistributedSensorsMap, ispace_mapshare::mrpt_plugin)

 public:
  /** \brief [<prefix>_likelihoodOpts] of the ini. */
  struct TLikelihoodOptions : public mrpt::config::CLoadableOptions {
    double slope_sigma_deg = 2.0;  ///< slope-difference std-dev (deg)
    double match_weight = 20.0;    ///< log-likelihood per unit of matched/scan points
    double slope_miss_loglik = -2.0;
    int decimation = 2;  ///< every n-th scan point
    double scale = 1.0;  ///< overall factor on the term (0 disables it)
    double field_weight = 0.0;  ///< structure-distance term weight (0 = the paper's terms only)
    double field_sigma = 0.05;  ///< its std-dev (m)

    void loadFromConfigFile(const mrpt::config::CConfigFileBase& source,
                            const std::string& section) override;
    void saveToConfigFile(mrpt::config::CConfigFileBase& target,
                          const std::string& section) const override;
    DistributedSensorTermParams toTermParams() const;
  } likelihoodOptions;

  CDistributedSensorsMap() = default;

  bool isEmpty() const override { return true; }
  void saveMetricMapRepresentationToFile(const std::string& prefix) const override;
  void getVisualizationInto(mrpt::opengl::CSetOfObjects& o) const override;
  std::string asString() const override;

  MAP_DEFINITION_START(CDistributedSensorsMap)
  TLikelihoodOptions likelihoodOpts;
  MAP_DEFINITION_END(CDistributedSensorsMap)

 private:
  void internal_clear() override {}
  bool internal_insertObservation(
      const mrpt::obs::CObservation&,
      const std::optional<const mrpt::poses::CPose3D>& = std::nullopt) override {
    return false;
  }
  double internal_computeObservationLikelihood(
      const mrpt::obs::CObservation& obs, const mrpt::poses::CPose3D& takenFrom) const override;
  bool internal_canComputeObservationLikelihood(const mrpt::obs::CObservation& obs) const override;
};

}  // namespace ispace_mapshare::mrpt_plugin

extern "C" {
/** \brief Registers the plugin's classes with MRPT's RTTI (idempotent). Called by the library's
 * initializer too; call it explicitly when linking the plugin, so that `--as-needed` linking can
 * never drop the registration. */
void ispace_mapshare_mrpt_plugin_register_classes();
}
