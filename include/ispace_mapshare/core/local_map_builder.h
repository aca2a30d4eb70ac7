/** \file
 * \brief Builds a fixed sensor's static local map from its own scans (paper §II.b).
 *
 * A fixed sensor sees the same scene thousands of times, so a cell's occupancy is its hit
 * frequency: scans whose beam ended in it over scans that observed it (ended in it or passed
 * through it: free-space ray clearing), with a small Beta prior. People walking by occupy a
 * cell in a few percent of the scans and fade out; walls stay, including walls seen at grazing
 * angles, which a log-odds update with clearing erodes (hit in a third of the scans, passed
 * through in the rest).
 */
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/core/local_map.h"

namespace ispace_mapshare {

struct LocalMapBuilderParams {
  double resolution = 0.1;         ///< cell size (m); the paper uses 100 mm
  double max_range = 5.0;          ///< monitoring range (m): returns beyond it are not inserted
  bool clear_free_space = true;    ///< count the cells beams pass through as observed free
  bool clear_on_no_return = true;  ///< +Inf / beyond max_range clears the ray up to max_range
  double prior_hits = 0.5;         ///< Beta prior of the hit frequency (pseudo-counts)
  double prior_misses = 2.0;
  /** The cells of the sensor's rays are kept (walked once, read per scan) up to this many
   * (about 6 bytes each); a scan layout with more (very many beams) is walked per scan instead,
   * the same cells. */
  size_t max_ray_cells = 4000000;
  LocalMapFeatureParams features = staticDefaults();

  /** A cell hit in a quarter of the scans that observed it (and in at least 3) is static. */
  static LocalMapFeatureParams staticDefaults() {
    LocalMapFeatureParams f;
    f.static_probability = 0.25;
    f.min_hits = 3;
    return f;
  }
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

  /** \brief The accumulated counts as bytes (so a restarted unit keeps its map; files: io). */
  std::string serialize() const;
  /** \brief Restores counts from serialize()'s bytes; throws std::runtime_error naming \a source
   * if they are truncated, not a local map or of another grid (resolution / size). The builder
   * is unchanged on error. */
  void deserialize(const std::string& bytes, const std::string& source);

 private:
  LocalMapBuilderParams p_;
  LocalMap::Geometry geom_;
  std::vector<uint32_t> hits_, misses_;
  std::vector<double> sum_x_, sum_y_;
  std::vector<uint8_t> observed_;
  std::vector<uint32_t> sum_n_;  ///< beams averaged into the centroid
  std::vector<uint32_t> mark_;   ///< per-scan stamp: one update per cell and scan
  uint32_t scan_stamp_ = 0;
  size_t scans_ = 0;
  /** The cells each beam of the sensor's scans passes, in order from the sensor, with the
   * distance at which the ray (sampled every half cell) is first in each: the sensor does not
   * move, so its rays are walked once and then read (rebuilt when the scans' beam layout or
   * reach changes). */
  struct Rays {
    double angle_min = 0.0, angle_increment = 0.0, reach = -1.0;
    size_t beams = 0;
    std::vector<uint32_t> begin;  ///< beam b's cells: [begin[b], begin[b + 1])
    std::vector<int32_t> cell;
    std::vector<float> enter;  ///< (m)
  };
  Rays rays_;
  /** Each beam's direction (cosine, sine) for the scans' beam layout: the sensor's scans share
   * it, so it is computed once per layout. */
  struct Directions {
    double angle_min = 0.0, angle_increment = 0.0;
    std::vector<double> c, s;
  };
  Directions dirs_;
  const Directions& directionsFor(const LaserScan2D& scan);
  /** The cache for \a scan's layout; null when it would exceed max_ray_cells (a scan of very
   * many beams): its rays are then walked per scan, the same cells. */
  const Rays* raysFor(const LaserScan2D& scan, double reach);
  /** Calls visit(cell, distance) for each cell the ray at \a angle passes within \a reach, in
   * order, sampled every half cell; stops when visit returns false. */
  template <typename Visit>
  void walkRay(double angle, double reach, Visit&& visit) const;
};

}  // namespace ispace_mapshare
