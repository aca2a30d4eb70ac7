/** \file
 * \brief The static local occupancy grid of one fixed sensor, in that sensor's frame, with the
 * features the comparisons need (static cells with sub-cell centroids and normals, a nearest-
 * static-cell lookup, the paper's two representative points). Immutable once built, so one
 * instance can be shared by every particle and every thread.
 */
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "ispace_mapshare/core/geometry.h"

namespace ispace_mapshare {

/** \brief An occupied cell of the static structure. */
struct StaticCell {
  int index = -1;         ///< cell index in the grid (row-major, row = y)
  Point2 centroid;        ///< mean of the hits that fell in the cell (cell centre if unknown)
  Point2 normal;          ///< unit normal of the local structure; (0,0) when it is not a line
  float probability = 0;  ///< occupancy probability
};

/** \brief The paper's two representative points (Fig. 7(a)): the cells with the highest
 * occupancy; among ties, the farthest and the closest from the sensor. */
struct RepresentativePoints {
  bool valid = false;
  Point2 p1;  ///< farthest (centroid of the cell's hits)
  Point2 p2;  ///< closest
  int cell1 = -1;
  int cell2 = -1;
};

/** \brief Features derived when a LocalMap is built. */
struct LocalMapFeatureParams {
  double static_probability = 0.8;  ///< a cell at or above this is static structure
  int min_hits = 3;                 ///< ... and must have been hit this many times
  double normal_radius = 0.3;       ///< neighbourhood (m) for the structure normal
  double nearest_radius = 0.6;      ///< nearest-static-cell lookup reaches this far (m)
  double tie_tolerance = 1e-3;      ///< log-odds difference treated as a tie
};

class LocalMap {
 public:
  using ConstPtr = std::shared_ptr<const LocalMap>;

  /** \brief Grid geometry: cell (i, j) covers [ox + i*res, ox + (i+1)*res) x [oy + j*res, ...). */
  struct Geometry {
    double resolution = 0.1;
    double origin_x = 0.0;
    double origin_y = 0.0;
    int width = 0;
    int height = 0;
  };

  /** \brief Builds the map and its features from raw per-cell data (all vectors width*height).
   * \param log_odds occupancy log-odds per cell
   * \param hits number of hits per cell (0 if unknown; then static needs only the probability)
   * \param centroids per-cell mean hit position, or empty to use cell centres
   * \param observed whether a cell was ever observed (empty = all observed) */
  static ConstPtr build(const Geometry& g, std::vector<float> log_odds, std::vector<uint16_t> hits,
                        std::vector<Point2> centroids, std::vector<uint8_t> observed,
                        const LocalMapFeatureParams& p = {});

  const Geometry& geometry() const { return geom_; }
  double resolution() const { return geom_.resolution; }
  int width() const { return geom_.width; }
  int height() const { return geom_.height; }

  /** \brief Cell index of a point in the sensor frame, or -1 outside the grid. */
  int cellIndex(const Point2& p) const {
    const int i = axisCell(p.x, geom_.origin_x, geom_.resolution, geom_.width);
    if (i < 0) return -1;
    const int j = axisCell(p.y, geom_.origin_y, geom_.resolution, geom_.height);
    return j < 0 ? -1 : j * geom_.width + i;
  }
  Point2 cellCenter(int idx) const {
    return {geom_.origin_x + (idx % geom_.width + 0.5) * geom_.resolution,
            geom_.origin_y + (idx / geom_.width + 0.5) * geom_.resolution};
  }
  float logOdds(int idx) const { return log_odds_[idx]; }
  float probability(int idx) const;
  bool observed(int idx) const { return observed_.empty() || observed_[idx] != 0; }
  /** \brief Whether the sensor ever had a return within \a radius (m) of cell \a idx (true
   * without hit counts: nothing can then be said). People walk where the sensor saw the floor
   * free: a robot return there is a person, not evidence against the sensor's pose. */
  bool hitWithin(int idx, double radius) const;
  /** \brief Whether a cell belongs to the static structure. */
  bool isStatic(int idx) const { return static_slot_[idx] >= 0; }
  /** \brief Nearest static cell within nearest_radius of a point, or nullptr. */
  const StaticCell* nearestStatic(const Point2& p) const {
    const int idx = cellIndex(p);
    if (idx < 0) return nullptr;
    const int k = nearest_[idx];
    return k < 0 ? nullptr : &static_cells_[k];
  }
  const std::vector<StaticCell>& staticCells() const { return static_cells_; }
  const RepresentativePoints& representativePoints() const { return rep_; }
  const LocalMapFeatureParams& featureParams() const { return fparams_; }
  /** \brief The raw per-cell data the map was built from (for serialization). */
  const std::vector<float>& logOddsData() const { return log_odds_; }
  const std::vector<uint16_t>& hitsData() const { return hits_; }
  const std::vector<Point2>& centroidsData() const { return centroids_; }
  const std::vector<uint8_t>& observedData() const { return observed_; }
  /** \brief Static cell slot of a cell index (-1 if not static). */
  int staticSlot(int idx) const { return static_slot_[idx]; }

 private:
  LocalMap() = default;
  void computeFeatures();
  void findStaticCells();
  void computeNormals();
  void computeNearest();
  void findRepresentativePoints();

  Geometry geom_;
  LocalMapFeatureParams fparams_;
  std::vector<float> log_odds_;
  std::vector<uint16_t> hits_;
  std::vector<Point2> centroids_;
  std::vector<uint8_t> observed_;
  std::vector<StaticCell> static_cells_;
  std::vector<int> static_slot_;  ///< per cell: slot in static_cells_ or -1
  std::vector<int> nearest_;      ///< per cell: slot of the nearest static cell or -1
  RepresentativePoints rep_;
};

}  // namespace ispace_mapshare
