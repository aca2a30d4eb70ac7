/** \file
 * \brief Builds a fixed sensor's static local map from its own scans (paper §II.b): log-odds
 * occupancy with free-space ray clearing, so people walking by fade out while walls stay.
 */
#pragma once

#include <cstdint>
#include <vector>

#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

struct LocalMapBuilderParams {
  double resolution = 0.1;     ///< cell size (m); the paper uses 100 mm
  double max_range = 5.0;      ///< monitoring range (m): returns beyond it are not inserted
  double log_odds_hit = 0.85;  ///< added to a cell a beam ends in
  double log_odds_miss = -0.4; ///< added to each cell a beam passes through
  double log_odds_min = -4.0;
  double log_odds_max = 3.5;
  bool clear_on_no_return = true;  ///< +Inf / beyond max_range clears the ray up to max_range
  LocalMapFeatureParams features;
};

class LocalMapBuilder {
 public:
  explicit LocalMapBuilder(const LocalMapBuilderParams& p = {});

  /** \brief Inserts one scan taken by the fixed sensor (sensor frame). Returns the reason a scan
   * was rejected (kOk if inserted). */
  ScanError insertScan(const LaserScan2D& scan);

  /** \brief Number of scans inserted so far. */
  size_t scanCount() const { return scans_; }
  /** \brief Builds the immutable map (with features) from what was inserted so far. */
  LocalMap::ConstPtr build() const;
  const LocalMapBuilderParams& params() const { return p_; }
  void clear();

 private:
  void updateCell(int idx, double delta);

  LocalMapBuilderParams p_;
  LocalMap::Geometry geom_;
  std::vector<float> log_odds_;
  std::vector<uint16_t> hits_;
  std::vector<double> sum_x_, sum_y_;
  std::vector<uint8_t> observed_;
  std::vector<uint32_t> sum_n_;              ///< beams averaged into the centroid
  std::vector<uint32_t> mark_;  ///< per-scan stamp: one update per cell and scan
  uint32_t scan_stamp_ = 0;
  size_t scans_ = 0;
};

}  // namespace ispace_mapshare
