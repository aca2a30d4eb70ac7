/** \file
 * \brief ROS-free wrapper of MRPT's CMetricMapBuilderRBPF (grid-based FastSLAM), shared by the
 * SLAM node and the offline replay. It appends the distributed-sensor observation (the plugin's
 * term) to the sensory frame while sensors are in range.
 */
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "ispace_mapshare/core/distributed_sensor_term.h"
#include "ispace_mapshare/core/geometry.h"
#include "ispace_mapshare/core/grid_map.h"
#include "ispace_mapshare/core/laser_scan.h"
#include "ispace_mapshare/slam/distance_field.h"
#include "ispace_mapshare/refine/joint_refinement.h"
#include "ispace_mapshare/slam/improved_proposal.h"

namespace mrpt::obs {
class CSensoryFrame;
}

namespace ispace_mapshare {

/** \brief The joint refinement's parameters as SlamEngine reads them from \a ini_file
 * ([JointRefinement], with the odometry noise of [MotionModel]): what the companion node refines
 * with, so that a profile's refinement is the same in mapshare_replay and in the nodes. Throws
 * std::invalid_argument naming the file (missing) or the key (unknown, out of range). */
JointRefineParams loadJointRefineParams(const std::string& ini_file);

struct SlamEngineParams {
  std::string ini_file;                 ///< MRPT ini ([MappingApplication], [MotionModel])
  int particles = 0;                    ///< overrides sampleSize when > 0
  uint64_t seed = 1;                    ///< MRPT's global random generator is seeded with it
  double robot_max_range = 5.0;         ///< robot returns beyond this are not used (paper: 5 m)
  bool distributed_sensor_term = true;  ///< append the distributed-sensor observation when given
  /** Scale of the plugin term set at run time (1 = as in the ini); lets one ini serve the
   * comparison modes. */
  double term_scale = 1.0;
};

/** \brief One processed robot scan, for trajectories re-evaluated against the final map. */
struct ScanRecord {
  double stamp = 0.0;
  Pose2 odom;         ///< odom -> base_link at the stamp
  int keyframe = -1;  ///< index into the particle paths of the last RBPF step at or before it
};

class SlamEngine {
 public:
  /** \brief Loads the ini, checks that every requested map type is registered (throws
   * MapTypeError naming it), initialises the RBPF at the origin. */
  explicit SlamEngine(const SlamEngineParams& p);
  ~SlamEngine();
  SlamEngine(const SlamEngine&) = delete;
  SlamEngine& operator=(const SlamEngine&) = delete;

  /** \brief Feeds one robot scan with the odometry (odom -> base_link) at its stamp and the
   * laser's pose on base_link. \a sensors are the fixed sensors in range (may be empty).
   * Returns true if the particle filter ran (the robot moved enough). */
  bool processScan(const LaserScan2D& scan, const Pose2& odom, const Pose2& laser_on_base,
                   const std::vector<SharedSensor>& sensors);

  /** \brief Current pose of base_link in the map: the best particle at the last RBPF step,
   * moved by the odometry since. */
  Pose2 currentPose() const;
  /** \brief map -> odom such that map -> odom -> base_link = currentPose(). */
  Pose2 mapToOdom() const;
  /** \brief Weighted covariance of the particles' last poses (x, y, yaw). */
  Eigen::Matrix3d poseCovariance() const;
  std::vector<Pose2> particlePoses() const;
  /** \brief Index of the most likely particle. */
  size_t bestParticle() const;
  /** \brief The best particle's occupancy grid. */
  GridMap map() const;
  /** \brief One scan to draw into a map (renderMap()). */
  struct RenderScan {
    Pose2 pose;                          ///< base_link in the map
    Pose2 laser_on_base;
    const LaserScan2D* scan = nullptr;
  };
  /** \brief An occupancy grid drawn from \a scans at their poses, with the ini's grid options
   * (resolution, insertion): the map of a refined trajectory. */
  GridMap renderMap(const std::vector<RenderScan>& scans) const;
  /** \brief Pose of base_link for every processed scan, along the *current* best particle's
   * path (call at the end for the trajectory that matches the final map). */
  std::vector<std::pair<double, Pose2>> trajectory() const;
  /** \brief The best particle's pose at each RBPF step, stamped with the step's scan: the
   * trajectory() of the steps alone (the poses the filter estimated; between them trajectory()
   * moves by the odometry). */
  std::vector<std::pair<double, Pose2>> keyframeTrajectory() const;
  /** \brief trajectory() at the processed scans stamped \a stamps (within 1 us); false where no
   * processed scan has that stamp. O(log n) per stamp. */
  std::vector<bool> posesAt(const std::vector<double>& stamps, std::vector<Pose2>& poses) const;
  const std::vector<ScanRecord>& scans() const { return scans_; }
  /** \brief Improved proposal: the proposals fitted so far, and the particles that needed one
   * (copies of one particle by the resampling share theirs). */
  std::pair<size_t, size_t> proposalFits() const { return {proposals_fitted_, proposals_needed_}; }
  /** \brief ProposalParams::track_scans: scans checked against the previous scan / of them
   * corrected (the wheels had slipped). */
  std::pair<size_t, size_t> trackedScans() const { return {tracked_scans_, tracked_matched_}; }
  /** \brief Number of RBPF steps so far. */
  int keyframes() const { return keyframes_; }
  /** \brief Whether the ini contains the plugin map (the term is live). */
  bool hasDistributedSensorsMap() const { return has_plugin_map_; }
  const SlamEngineParams& params() const { return p_; }
  /** \brief The final joint refinement's parameters: the ini's [JointRefinement], with the
   * odometry noise of its [MotionModel]. */
  const JointRefineParams& refineParams() const { return refine_; }

 private:
  /** One RBPF step with the improved proposal (ini section [ImprovedProposal]) when the robot
   * moved a keyframe distance: per particle fitProposal() on its own grid, a draw, the weight
   * (Laplace marginal + the plugin term) and the path; resampling on low ESS; map insertion. */
  bool improvedStep(mrpt::obs::CSensoryFrame& sf, const std::vector<Point2>& scan_in_base,
                    const Pose2& odom);
  /** One particle's proposal: the Gaussian fitted on its reference scans, or the motion model
   * (\a pred, \a cov) when the scan matches too little of them. No shared state: the
   * particles are matched in parallel (ProposalParams::threads). */
  struct Proposal {
    Pose2 mean;
    Eigen::Matrix3d covariance;
    bool matched = false;  ///< false: the motion model (the scan matched too little)
    double fraction = 0.0;  ///< of the scan matched at the fit's optimum (= mean when matched)
  };
  Proposal proposeParticle(const Pose2& pred, const Eigen::Matrix3d& cov,
                           const std::vector<Point2>& scan,
                           const std::vector<SurfaceElement>& refs) const;
  /** \a params: other than the engine's (the tracking's window), or null. */
  Proposal fitOnField(const DistanceField& field, const Pose2& pred, const Eigen::Matrix3d& cov,
                      const std::vector<Point2>& scan, const ProposalParams* params = nullptr) const;
  /** The scan points the proposal matches (ProposalParams::match_range, edge_margin). */
  std::vector<Point2> matchPoints(const std::vector<Point2>& scan_in_base) const;
  /** The motion model's covariance of an odometry step, in the frame it starts from. */
  Eigen::Matrix3d motionCovariance(const Pose2& delta) const;
  /** ProposalParams::track_scans: the scan's pose in the odometry chain, \a pred (the chain
   * moved by the wheels' \a step), or where it matches the previous scan when \a step does not
   * (a slip). */
  Pose2 trackScan(const std::vector<Point2>& scan_in_base, const Pose2& pred, const Pose2& step);

 public:
  /** A reference scan as the step reads it (internal). */
  struct RefScanView {
    size_t path_index;
    const std::vector<SurfaceElement>* elements;
  };

 private:

  struct Impl;
  std::unique_ptr<Impl> impl_;
  SlamEngineParams p_;
  JointRefineParams refine_;
  std::vector<ScanRecord> scans_;
  bool scans_sorted_ = true;    ///< scans_ in increasing stamps (posesAt() bisects)
  size_t proposals_fitted_ = 0, proposals_needed_ = 0;  ///< improved proposal: fits / particles
  std::vector<Pose2> kf_odom_;  ///< odometry at each RBPF step
  int keyframes_ = 0;
  bool has_plugin_map_ = false;
  bool have_odom_ = false;
  Pose2 last_odom_;  ///< the chain the filter runs on (the wheels', or tracked: track_scans)
  Pose2 raw_odom_;   ///< the wheels' odometry at the last scan (map -> odom is against it)
  size_t tracked_scans_ = 0, tracked_matched_ = 0;
};

}  // namespace ispace_mapshare
