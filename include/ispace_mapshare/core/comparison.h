/** \file
 * \brief The paper's comparison of one robot scan with one fixed sensor's local map (Fig. 5(1)
 * slope comparison + Fig. 5(3) matched cells) as one log-likelihood. The sensor filters weigh
 * their particles with it and the MRPT plugin adds it to every robot particle: one function, one
 * parameter struct, so the two can never disagree on what a comparison means.
 */
#pragma once

#include <cstddef>
#include <vector>

#include "ispace_mapshare/core/cell_correspondence.h"
#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/local_map.h"
#include "ispace_mapshare/core/slope_comparison.h"

namespace ispace_mapshare {

struct ComparisonParams {
  /** The paper's "conventional matching": the count of matched cells is the only likelihood
   * (no slope term, no penalty for conflicting points). */
  bool count_only = false;
  double slope_sigma = deg2rad(3.0);  ///< std-dev of the slope-difference likelihood (rad)
  double slope_miss_loglik = -2.0;    ///< log-likelihood when the slope cannot be measured
  /** A slope whose pairing stays farther than this (m) after rotation compensation is a wrong
   * pairing: it counts as unmeasured (paper §III.b: the two points "may not be correct"). */
  double slope_max_pairing_distance = 0.3;
  /** Outlier floor of the slope log-likelihood (a robust Gaussian): one wrong slope cannot
   * outweigh many matched cells. */
  double slope_outlier_loglik = -4.5;
  double match_weight = 20.0;    ///< log-likelihood per unit of correspondenceScore()
  double conflict_weight = 1.0;  ///< a conflicting point cancels this many matched ones
  SlopeComparisonParams slope;
  CorrespondenceParams correspondence;
};

/** \brief One comparison's parts. */
struct Comparison {
  double loglik = 0.0;  ///< slope term (unless count_only) + match_weight * score
  SlopeResult slope;    ///< not computed (ok() false) when count_only
  CorrespondenceResult cells;
  double score = 0.0;  ///< correspondenceScore() with the mode's conflict weight
};

/** \brief The slope term alone: a robust Gaussian on the slope difference, slope_miss_loglik
 * when the slope is unmeasured or its pairing is wrong. */
double slopeLogLikelihood(const SlopeResult& s, const ComparisonParams& p);

/** \brief Compares \a scan_in_sensor (robot scan points in the sensor frame) with \a map. */
Comparison compareScan(const LocalMap& map, const std::vector<Point2>& scan_in_sensor,
                       const ComparisonParams& p);

}  // namespace ispace_mapshare
