// rostest: the nodes on the simulated paper bag. Asserts map -> sensor_i from TF near the ground
// truth, /tf_static carrying every converged sensor, /map and map -> odom published, and
// save_calibration writing a YAML that loads back to the same poses.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <set>

#include "ispace_mapshare/PosesAt.h"
#include "ispace_mapshare/SensorEstimateArray.h"
#include "ispace_mapshare/io/calibration.h"
#include "ispace_mapshare/eval/evaluation.h"
#include "ispace_mapshare/ros/conversions.h"

using namespace ispace_mapshare;

namespace {
struct Fixture {
  std::set<std::string> static_children;
  std::map<std::string, ros::Time> last_map_tf;  ///< per child of map on /tf, its last stamp
  int map_tf = 0, repeated_map_tf = 0;  ///< ... and how often a stamp came twice
  SensorEstimateArray::ConstPtr sensors;
  bool have_map = false;
};
}  // namespace

TEST(PaperScenario, SensorsCalibratedThroughTheNodes) {
  ros::NodeHandle nh, pnh("~");
  const std::string gt_file = pnh.param<std::string>("ground_truth", "");
  const std::string cal_dir = pnh.param<std::string>("calibration_dir", "");
  const double duration = pnh.param("bag_duration", 83.5);
  const double xy_tol = pnh.param("xy_tolerance", 0.5),
               yaw_tol = deg2rad(pnh.param("yaw_tolerance_deg", 5.0));
  const int min_ok = pnh.param("min_sensors_within_tolerance", 4);
  const std::string replay_file = pnh.param<std::string>("replay_calibration", "");
  const double parity_xy = pnh.param("parity_xy_tolerance", 0.02),
               parity_yaw = deg2rad(pnh.param("parity_yaw_tolerance_deg", 0.2));
  const double parity_unguessed_xy = pnh.param("parity_unguessed_xy_tolerance", parity_xy),
               parity_unguessed_yaw =
                   deg2rad(pnh.param("parity_unguessed_yaw_tolerance_deg", rad2deg(parity_yaw)));
  std::set<int> unguessed;
  const std::string sensors_file = pnh.param<std::string>("sensors", "");
  if (!sensors_file.empty())
    for (const SensorConfig& c : loadSensorsYaml(sensors_file))
      if (!c.has_initial_pose) unguessed.insert(c.id);
  // Played fast (the 10 Hz laser at 4x: 40 Hz), the nodes must keep up: no scan dropped.
  const bool expect_no_drops = pnh.param("expect_no_drops", false);
  std::vector<int> expect_unseen;
  pnh.param("expect_unseen", expect_unseen, std::vector<int>{});
  const auto truth = loadGroundTruthSensors(gt_file);
  ASSERT_FALSE(truth.empty());

  Fixture f;
  tf2_ros::Buffer tf;
  tf2_ros::TransformListener listener(tf);
  auto s1 = nh.subscribe<tf2_msgs::TFMessage>("/tf_static", 10,
                                              [&](const tf2_msgs::TFMessage::ConstPtr& m) {
                                                for (const auto& t : m->transforms)
                                                  if (t.header.frame_id == "map")
                                                    f.static_children.insert(t.child_frame_id);
                                              });
  // The nodes' map -> odom and map -> tracking sensors on /tf: never one stamp twice (every
  // listener prints TF_REPEATED_DATA for it; seen under a bag's /clock at 4x).
  auto s0 = nh.subscribe<tf2_msgs::TFMessage>(
      "/tf", 200, [&](const tf2_msgs::TFMessage::ConstPtr& m) {
        for (const auto& t : m->transforms) {
          if (t.header.frame_id != "map") continue;
          ++f.map_tf;
          ros::Time& last = f.last_map_tf[t.child_frame_id];
          f.repeated_map_tf += t.header.stamp == last;
          last = t.header.stamp;
        }
      });
  auto s2 = nh.subscribe<SensorEstimateArray>(
      "/sensor_pose_node/sensors", 1,
      [&](const SensorEstimateArray::ConstPtr& m) { f.sensors = m; });
  // The sensor units' own local maps (local_map_node), latched in each sensor's frame.
  std::map<std::string, int> unit_maps;
  std::vector<ros::Subscriber> unit_subs;
  for (const auto& [id, pose] : truth) {
    const std::string ns = "/sensor_" + std::to_string(id);
    unit_subs.push_back(nh.subscribe<nav_msgs::OccupancyGrid>(
        ns + "/local_map", 1, [&unit_maps, ns](const nav_msgs::OccupancyGrid::ConstPtr& m) {
          if (m->header.frame_id == ns.substr(1) && !m->data.empty()) ++unit_maps[ns];
        }));
  }
  // /diagnostics (diagnostic_updater, as amcl and urg_node): the last level of each node's status.
  std::map<std::string, int> diag_level;
  std::map<std::string, std::string> diag_message;
  std::map<std::string, std::string> diag_values;  // "status name/key" -> value
  auto s4 = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 20, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
        for (const auto& st : m->status) {
          diag_level[st.name] = st.level;
          diag_message[st.name] = st.message;
          for (const auto& kv : st.values) diag_values[st.name + "/" + kv.key] = kv.value;
        }
      });
  nav_msgs::Path::ConstPtr steps;
  auto s5 = nh.subscribe<nav_msgs::Path>(
      "/mapshare_slam_node/trajectory", 1,
      [&steps](const nav_msgs::Path::ConstPtr& m) { steps = m; });
  auto s3 = nh.subscribe<nav_msgs::OccupancyGrid>(
      "/map", 1, [&](const nav_msgs::OccupancyGrid::ConstPtr& m) {
        f.have_map = m->info.width > 0 && !m->data.empty();
      });

  // Wait (wall clock bounded) until simulated time passes the end of the bag.
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(500.0);
  ros::Time start;
  while (ros::ok() && ros::WallTime::now() < deadline) {
    ros::spinOnce();
    ros::WallDuration(0.05).sleep();
    const ros::Time now = ros::Time::now();
    if (start.isZero() && !now.isZero()) start = now;
    // /clock stops with the bag's last message, a little before its nominal end.
    if (!start.isZero() && (now - start).toSec() > duration - 1.0) break;
  }
  ASSERT_FALSE(start.isZero()) << "no /clock: the bag did not play";
  ASSERT_GT((ros::Time::now() - start).toSec(), duration - 1.0) << "timed out before the bag ended";
  // Let the nodes finish the last scans and publish (wall time: simulated time has stopped).
  for (int k = 0; k < 30; ++k) {
    ros::spinOnce();
    ros::WallDuration(0.1).sleep();
  }
  for (int k = 0; k < 40 && (!f.sensors || !f.have_map); ++k) {
    ros::spinOnce();
    ros::WallDuration(0.1).sleep();
  }
  // Saving the map publishes the final trajectory; the companion re-evaluates the sensors in it
  // (what mapshare_replay does at the end of a bag) and publishes them again.
  std_srvs::Trigger save_map;
  ASSERT_TRUE(ros::service::call("/mapshare_slam_node/save_map", save_map));
  EXPECT_TRUE(save_map.response.success) << save_map.response.message;
  const SensorEstimateArray::ConstPtr before = f.sensors;
  for (int k = 0; k < 50 && f.sensors == before; ++k) {
    ros::spinOnce();
    ros::WallDuration(0.1).sleep();
  }
  EXPECT_NE(f.sensors, before) << "no estimates after the final trajectory";
  EXPECT_TRUE(f.have_map) << "/map was never published";
  for (const auto& [id, pose] : truth)
    EXPECT_GT(unit_maps["/sensor_" + std::to_string(id)], 0)
        << "no local map from the unit of sensor " << id;
  ASSERT_TRUE(f.sensors) << "/sensor_pose_node/sensors was never published";
  EXPECT_TRUE(tf.canTransform("map", "odom", ros::Time(0))) << "no map -> odom";
  EXPECT_GT(f.map_tf, 100);
  EXPECT_EQ(f.repeated_map_tf, 0) << "of " << f.map_tf << " transforms from map on /tf";

  int ok = 0;
  std::string log;
  std::map<int, Pose2> from_tf;
  for (const auto& s : f.sensors->sensors) {
    if (std::find(expect_unseen.begin(), expect_unseen.end(), s.id) != expect_unseen.end()) {
      EXPECT_EQ(s.state, SensorEstimate::UNSEEN) << s.frame_id;
      EXPECT_EQ(s.comparisons, 0u) << s.frame_id;
      EXPECT_FALSE(tf.canTransform("map", s.frame_id, ros::Time(0)))
          << s.frame_id << " must not be broadcast";
      continue;
    }
    ASSERT_TRUE(truth.count(s.id)) << "no ground truth for sensor " << s.id;
    Pose2 p;
    std::string err;
    ASSERT_TRUE(tf.canTransform("map", s.frame_id, ros::Time(0), &err))
        << s.frame_id << ": " << err;
    ASSERT_TRUE(ros_conv::fromTransformMsg(
        tf.lookupTransform("map", s.frame_id, ros::Time(0)).transform, p));
    from_tf[s.id] = p;
    const PoseError e = poseError(p, truth.at(s.id));
    ok += e.xy < xy_tol && e.yaw < yaw_tol;
    log += s.frame_id + ": " + std::to_string(e.xy) + " m, " + std::to_string(rad2deg(e.yaw)) +
           " deg, state " + std::to_string(s.state) + "\n";
    if (s.state == SensorEstimate::CONVERGED) {
      EXPECT_TRUE(f.static_children.count(s.frame_id))
          << s.frame_id << " converged but is not on /tf_static";
    }
  }
  std::cout << log;
  EXPECT_GE(ok, min_ok) << log;

  // One code path: mapshare_replay on the same bag with the same seed gives the same sensors.
  if (!replay_file.empty()) {
    const Calibration r = loadCalibrationYaml(replay_file);
    std::string diff;
    for (const auto& e : r.sensors) {
      if (!from_tf.count(e.id)) {
        EXPECT_EQ(e.state, SensorState::kUnseen) << "replay: sensor " << e.id;
        continue;
      }
      const PoseError d = poseError(from_tf.at(e.id), e.pose);
      diff += "sensor " + std::to_string(e.id) + ": nodes - replay " + std::to_string(d.xy) +
              " m, " + std::to_string(rad2deg(d.yaw)) + " deg\n";
      const bool searched = unguessed.count(e.id) > 0;
      EXPECT_LT(d.xy, searched ? parity_unguessed_xy : parity_xy) << "sensor " << e.id;
      EXPECT_LT(d.yaw, searched ? parity_unguessed_yaw : parity_yaw) << "sensor " << e.id;
    }
    std::cout << diff;
  }

  // ~refine: the joint refinement in the node (keyframes + sensors); the refined sensors come
  // back on ~sensors and /tf_static, closer to the truth than the filters.
  std_srvs::Trigger refine;
  ASSERT_TRUE(ros::service::call("/sensor_pose_node/refine", refine));
  EXPECT_TRUE(refine.response.success) << refine.response.message;
  std::cout << refine.response.message << "\n";
  for (int k = 0; k < 15; ++k) {  // TF ticks (wall time: the bag's clock has stopped)
    ros::spinOnce();
    ros::WallDuration(0.1).sleep();
  }
  const double refined_xy = pnh.param("refined_xy_tolerance", 0.05),
               refined_yaw = deg2rad(pnh.param("refined_yaw_tolerance_deg", 0.5));
  for (auto& [id, pose] : from_tf) {
    const std::string frame = "sensor_" + std::to_string(id);
    ASSERT_TRUE(ros_conv::fromTransformMsg(
        tf.lookupTransform("map", frame, ros::Time(0)).transform, pose));
    const PoseError e = poseError(pose, truth.at(id));
    std::cout << frame << " refined: " << e.xy << " m, " << rad2deg(e.yaw) << " deg\n";
    EXPECT_LT(e.xy, refined_xy) << frame;
    EXPECT_LT(e.yaw, refined_yaw) << frame;
    EXPECT_TRUE(f.static_children.count(frame)) << frame << " refined but not on /tf_static";
  }

  // Both nodes report on /diagnostics: the SLAM node mapping (OK), the companion its sensors.
  bool slam_diag = false, sensors_diag = false;
  for (const auto& [name, level] : diag_level) {
    if (name.find("robot SLAM") != std::string::npos) {
      slam_diag = true;
      EXPECT_EQ(level, diagnostic_msgs::DiagnosticStatus::OK) << name << ": " << diag_message[name];
    }
    sensors_diag |= name.find("fixed sensors") != std::string::npos;
  }
  EXPECT_TRUE(slam_diag) << "no 'robot SLAM' status on /diagnostics";
  EXPECT_TRUE(sensors_diag) << "no 'fixed sensors' status on /diagnostics";
  // The companion took the poses at its own stamps from ~poses_at, never the steps-only path.
  std::string from_service, from_path;
  for (const auto& [key, value] : diag_values) {
    if (key.find("trajectories (poses from ~poses_at)") != std::string::npos) from_service = value;
    if (key.find("trajectories (poses of the path)") != std::string::npos) from_path = value;
  }
  EXPECT_GT(std::atoi(from_service.c_str()), 0) << "'" << from_service << "'";
  EXPECT_EQ(from_path, "0");
  for (const char* key : {"robot SLAM/scans dropped", "fixed sensors/robot scans dropped"}) {
    std::string dropped;
    for (const auto& [k, value] : diag_values)
      if (k.size() >= std::strlen(key) && k.compare(k.size() - std::strlen(key), std::string::npos,
                                                     key) == 0)
        dropped = value;
    std::cout << key << ": " << dropped << "\n";
    EXPECT_FALSE(dropped.empty()) << "no '" << key << "' on /diagnostics";
    if (expect_no_drops) {
      EXPECT_EQ(dropped, "0") << key;
    }
  }

  // ~trajectory holds the RBPF steps; ~poses_at gives the same poses at their stamps, and says
  // "not found" for a stamp no scan had.
  ASSERT_TRUE(steps);
  ASSERT_GT(steps->poses.size(), 10u);
  ispace_mapshare::PosesAt at;
  for (const auto& ps : steps->poses) at.request.stamps.push_back(ps.header.stamp);
  at.request.stamps.push_back(ros::Time(1.0e6));
  ASSERT_TRUE(ros::service::call("/mapshare_slam_node/poses_at", at));
  ASSERT_EQ(at.response.found.size(), steps->poses.size() + 1);
  EXPECT_EQ(at.response.frame_id, "map");
  EXPECT_FALSE(at.response.found.back());
  int same = 0;
  for (size_t k = 0; k < steps->poses.size(); ++k)
    same += at.response.found[k] &&
            std::hypot(at.response.poses[k].position.x - steps->poses[k].pose.position.x,
                       at.response.poses[k].position.y - steps->poses[k].pose.position.y) < 1e-9;
  EXPECT_EQ(same, static_cast<int>(steps->poses.size()));

  // save_calibration (which refines again) writes a YAML that loads back to the poses on TF.
  std_srvs::Trigger srv;
  ASSERT_TRUE(ros::service::call("/sensor_pose_node/save_calibration", srv));
  EXPECT_TRUE(srv.response.success) << srv.response.message;
  const Calibration c = loadCalibrationYaml(cal_dir + "/calibration.yaml");
  ASSERT_EQ(c.sensors.size(), f.sensors->sensors.size());
  for (const auto& e : c.sensors) {
    if (!from_tf.count(e.id)) {
      EXPECT_EQ(e.state, SensorState::kUnseen) << "sensor " << e.id;
      continue;
    }
    const PoseError d = poseError(e.pose, from_tf.at(e.id));
    EXPECT_LT(d.xy, 0.05) << "sensor " << e.id;  // TF may lag the latest estimate by one tick
  }
  EXPECT_NE(readFile(cal_dir + "/sensors_static_tf.launch").find("static_transform_publisher"),
            std::string::npos);
  EXPECT_NE(readFile(cal_dir + "/sensors.urdf").find("<joint"), std::string::npos);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_paper_scenario");
  return RUN_ALL_TESTS();
}
