// Runs the core comparison machinery on the L-shaped synthetic room: builds a fixed sensor's
// local map, drives a (perfectly localised) robot past it and prints estimate vs truth.
#include <cstdio>
#include <cstdlib>

#include "ispace_mapshare/core/sensor_pose_filter.h"
#include "synthetic_scene.h"

using namespace ispace_mapshare;

int main() {
  const World2D world = synthetic::lShapedRoom();
  const Pose2 truth{0.3, 0.3, deg2rad(45)};
  const auto map = synthetic::buildLocalMap(world, truth, 50, 1, true, {1.0, 3.5}, {3.5, 1.0});
  SensorPoseFilter f;
  const Pose2 guess{truth.x + 0.6, truth.y - 0.8, truth.yaw + deg2rad(10)};
  f.initAround(guess, 0.7, deg2rad(10));
  std::mt19937_64 rng(1);
  std::printf("%-4s %-9s %-9s %-9s %-8s %-8s\n", "k", "x", "y", "yaw_deg", "matched", "state");
  for (int k = 0; k < 10; ++k) {
    const Pose2 robot{1.2 + 0.225 * k, 1.0 + 0.25 * k, 0.6 + 0.05 * k};
    const auto rec = f.update(*map, synthetic::robotScanWorld(world, robot, rng), k);
    const auto& e = f.estimate();
    std::printf("%-4d %-9.4f %-9.4f %-9.3f %-8d %-8s\n", k, e.mean.x, e.mean.y, rad2deg(e.mean.yaw),
                rec.matched_cells, toString(e.state));
  }
  const PoseError err = poseError(f.estimate().mean, truth);
  std::printf("truth %.4f %.4f %.3f | error %.4f m %.3f deg\n", truth.x, truth.y,
              rad2deg(truth.yaw), err.xy, rad2deg(err.yaw));
  return err.xy < 0.1 && rad2deg(err.yaw) < 1.0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
