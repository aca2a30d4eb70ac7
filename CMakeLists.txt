cmake_minimum_required(VERSION 3.10)
project(ispace_mapshare)

# Release by default, but never override what the user asked for.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# No -march=native: Debian's MRPT is built without SSE/AVX and Eigen's alignment must agree.
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# Calls inside the package's shared libraries go direct (and inline), not through the PLT: nothing
# interposes them (measured: ~5 % of the replay went to PLT stubs and un-inlined field lookups).
add_compile_options(-fno-semantic-interposition)

find_package(catkin REQUIRED COMPONENTS
  roscpp rosbag std_msgs std_srvs geometry_msgs sensor_msgs nav_msgs visualization_msgs
  tf2 tf2_ros tf2_geometry_msgs message_filters message_generation diagnostic_updater)
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(mrpt-maps REQUIRED)
find_package(mrpt-slam REQUIRED)
find_package(mrpt-ros1bridge REQUIRED)
find_package(Ceres 2 REQUIRED)
find_package(ZLIB REQUIRED)

add_message_files(FILES LocalMapData.msg SensorEstimate.msg SensorEstimateArray.msg)
add_service_files(FILES ResetSensor.srv PosesAt.srv)
generate_messages(DEPENDENCIES std_msgs geometry_msgs)

catkin_package(
  INCLUDE_DIRS include plugins/include
  LIBRARIES ispace_mapshare_core ispace_mapshare_io ispace_mapshare_mrpt_plugin ispace_mapshare_slam
            ispace_mapshare_refine
            ispace_mapshare_ros
  CATKIN_DEPENDS roscpp std_msgs geometry_msgs sensor_msgs nav_msgs message_runtime
  DEPENDS EIGEN3)

# One folder = one library. Dependencies point downwards only:
#   core <- io <- {sim, eval} ;  core <- plugin <- slam ;  core <- refine ;
#   {core, io, slam, refine} <- ros <- ros/tools
# ---------------------------------------------------------------------------------------------
# src/core: the paper's algorithms. Eigen only: no ROS, no OpenCV, no YAML, no simulator.
add_library(ispace_mapshare_core
  src/core/cell_correspondence.cpp
  src/core/comparison.cpp
  src/core/distributed_sensor_term.cpp
  src/core/grid_map.cpp
  src/core/laser_scan.cpp
  src/core/local_map.cpp
  src/core/local_map_builder.cpp
  src/core/map_sharing.cpp
  src/core/robot_detection.cpp
  src/core/scan_alignment.cpp
  src/core/sensor.cpp
  src/core/sensor_pose_filter.cpp
  src/core/slope_comparison.cpp)
target_include_directories(ispace_mapshare_core PUBLIC include ${EIGEN3_INCLUDE_DIR})

# src/io: YAML (sensors, calibration), grids, trajectories and CARMEN logs on disk.
add_library(ispace_mapshare_io
  src/io/calibration.cpp
  src/io/carmen_log.cpp
  src/io/map_io.cpp
  src/io/trajectory_io.cpp
  src/io/yaml_util.cpp)
target_link_libraries(ispace_mapshare_io PUBLIC ispace_mapshare_core yaml-cpp PRIVATE ZLIB::ZLIB)

# src/sim: worlds, scenarios, ray casting (tests, benchmarks, mapshare_simulate; not the nodes).
add_library(ispace_mapshare_sim src/sim/scenario.cpp src/sim/world.cpp src/sim/log_world.cpp)
target_link_libraries(ispace_mapshare_sim PUBLIC ispace_mapshare_io PRIVATE opencv_core opencv_imgcodecs)
target_include_directories(ispace_mapshare_sim SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# src/eval: errors against ground truth, reports and figures (OpenCV).
add_library(ispace_mapshare_eval src/eval/evaluation.cpp src/eval/trajectory_metrics.cpp)
target_link_libraries(ispace_mapshare_eval PUBLIC ispace_mapshare_io
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(ispace_mapshare_eval SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# plugins: the MRPT plugin (map type + observation type). Compiled against mrpt::obs's headers,
# linked to the core and MRPT's OpenCV-free libraries only (poses, serialization, config and what
# they need). mrpt::maps and mrpt::obs (CMetricMap, CObservation; libmrpt-obs needs libmrpt-img
# and OpenCV) are left to the program that loads it, which has them already: a map plugin is only
# used by a program with mrpt::maps (rbpf-slam, the package's SLAM library and tests).
add_library(ispace_mapshare_mrpt_plugin SHARED plugins/src/distributed_sensors_plugin.cpp)
target_include_directories(ispace_mapshare_mrpt_plugin PUBLIC plugins/include)
target_include_directories(ispace_mapshare_mrpt_plugin SYSTEM PRIVATE
  $<TARGET_PROPERTY:mrpt::obs,INTERFACE_INCLUDE_DIRECTORIES>)
target_compile_definitions(ispace_mapshare_mrpt_plugin PRIVATE
  $<TARGET_PROPERTY:mrpt::obs,INTERFACE_COMPILE_DEFINITIONS>)
target_link_libraries(ispace_mapshare_mrpt_plugin PUBLIC ispace_mapshare_core
  PRIVATE mrpt::poses mrpt::serialization mrpt::config mrpt::system)

# src/slam: SlamEngine around CMetricMapBuilderRBPF, guards around MRPT's map registry.
set(ISPACE_MAPSHARE_PLUGIN_SO
  "${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_LIB_DESTINATION}/libispace_mapshare_mrpt_plugin.so")
add_library(ispace_mapshare_slam src/slam/distance_field.cpp src/slam/improved_proposal.cpp src/slam/mrpt_map_registry.cpp
  src/slam/rbpf_resampling.cpp
  src/slam/slam_engine.cpp)
target_link_libraries(ispace_mapshare_slam PUBLIC ispace_mapshare_core ispace_mapshare_mrpt_plugin
  mrpt::slam mrpt::maps mrpt::obs mrpt::system mrpt::config)
target_compile_definitions(ispace_mapshare_slam PRIVATE ISPACE_MAPSHARE_PLUGIN_PATH="${ISPACE_MAPSHARE_PLUGIN_SO}")

# src/refine: the final joint least-squares refinement (robot keyframes + fixed sensors), Ceres.
add_library(ispace_mapshare_refine src/refine/global_search.cpp src/refine/joint_refinement.cpp
  src/refine/loop_closure.cpp src/refine/point_batch.cpp
  src/refine/live_global_search.cpp src/refine/live_robot_fit.cpp src/refine/robot_target.cpp
  src/refine/scan_localisation.cpp src/refine/sharing_refinement.cpp)
target_link_libraries(ispace_mapshare_refine PUBLIC ispace_mapshare_core PRIVATE Ceres::ceres)

# src/ros: conversions, node classes (thin shells around the core).
add_library(ispace_mapshare_ros
  src/ros/conversions.cpp
  src/ros/local_map_node.cpp
  src/ros/node_common.cpp
  src/ros/robot_step.cpp
  src/ros/sensor_pose_node.cpp
  src/ros/slam_node.cpp
  src/ros/visualization.cpp)
target_include_directories(ispace_mapshare_ros PUBLIC ${catkin_INCLUDE_DIRS})
target_link_libraries(ispace_mapshare_ros PUBLIC ispace_mapshare_slam ispace_mapshare_refine ispace_mapshare_io
  ${catkin_LIBRARIES})
target_compile_definitions(ispace_mapshare_ros PRIVATE ISPACE_MAPSHARE_SHARE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(ispace_mapshare_ros ${PROJECT_NAME}_generate_messages_cpp)

# src/ros/tools: the offline tools (replay, simulate).
add_library(ispace_mapshare_tools src/ros/tools/args.cpp src/ros/tools/bag_writer.cpp
  src/ros/tools/eval_tool.cpp src/ros/tools/import_tool.cpp src/ros/tools/replay_tool.cpp
  src/ros/tools/simulate_tool.cpp)
target_link_libraries(ispace_mapshare_tools PUBLIC ispace_mapshare_ros ispace_mapshare_sim ispace_mapshare_eval)
target_compile_definitions(ispace_mapshare_tools PRIVATE ISPACE_MAPSHARE_SHARE_DIR="${PROJECT_SOURCE_DIR}")

# src/nodes: the mains.
foreach(node local_map_node sensor_pose_node slam_node)
  add_executable(${node}_exe src/nodes/${node}_main.cpp)
  target_link_libraries(${node}_exe ispace_mapshare_ros)
endforeach()
set_target_properties(local_map_node_exe PROPERTIES OUTPUT_NAME local_map_node)
set_target_properties(sensor_pose_node_exe PROPERTIES OUTPUT_NAME sensor_pose_node)
set_target_properties(slam_node_exe PROPERTIES OUTPUT_NAME mapshare_slam_node)
foreach(tool eval import replay simulate)
  add_executable(mapshare_${tool} src/nodes/${tool}_main.cpp)
  target_link_libraries(mapshare_${tool} ispace_mapshare_tools)
endforeach()

install(TARGETS ispace_mapshare_core ispace_mapshare_io ispace_mapshare_sim ispace_mapshare_eval
  ispace_mapshare_mrpt_plugin ispace_mapshare_slam ispace_mapshare_refine ispace_mapshare_ros
  ispace_mapshare_tools mapshare_simulate mapshare_replay mapshare_import mapshare_eval
  local_map_node_exe sensor_pose_node_exe slam_node_exe
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/${PROJECT_NAME}/ plugins/include/${PROJECT_NAME}/
  DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY config launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

# ---------------------------------------------------------------------------------------------
# Tests
if(CATKIN_ENABLE_TESTING)
  # test/fixtures: small hand-made scenes shared by the tests.
  add_library(ispace_mapshare_test_fixtures STATIC test/fixtures/synthetic_scene.cpp)
  target_include_directories(ispace_mapshare_test_fixtures PUBLIC test)
  target_link_libraries(ispace_mapshare_test_fixtures PUBLIC ispace_mapshare_sim)

  catkin_add_gtest(test_core
    test/core/test_cell_correspondence.cpp
    test/core/test_laser_scan.cpp
    test/core/test_local_map.cpp
    test/core/test_map_sharing.cpp
    test/core/test_parallel.cpp
    test/core/test_point_grid.cpp
    test/core/test_robot_detection.cpp
    test/core/test_scan_alignment.cpp
    test/core/test_sensor_pose_filter.cpp
    test/core/test_slope_comparison.cpp)
  target_link_libraries(test_core ispace_mapshare_core ispace_mapshare_test_fixtures gtest_main)

  catkin_add_gtest(test_io test/io/test_calibration.cpp test/io/test_carmen_log.cpp test/io/test_map_io.cpp)
  target_compile_definitions(test_io PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(test_io ispace_mapshare_io gtest_main)

  catkin_add_gtest(test_eval test/eval/test_evaluation.cpp test/eval/test_trajectory_metrics.cpp)
  target_link_libraries(test_eval ispace_mapshare_eval gtest_main)

  catkin_add_gtest(test_sim test/sim/test_scenario.cpp test/sim/test_log_world.cpp)
  target_compile_definitions(test_sim PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(test_sim ispace_mapshare_sim gtest_main)

  # Loads the plugin through MRPT alone: this binary must not link it.
  catkin_add_gtest(test_plugin_loading test/plugin/test_plugin_loading.cpp src/slam/mrpt_map_registry.cpp)
  target_link_libraries(test_plugin_loading ispace_mapshare_core mrpt::maps mrpt::obs mrpt::system mrpt::config gtest_main)
  target_compile_definitions(test_plugin_loading PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    ISPACE_MAPSHARE_PLUGIN_PATH="${ISPACE_MAPSHARE_PLUGIN_SO}")
  add_dependencies(test_plugin_loading ispace_mapshare_mrpt_plugin)

  catkin_add_gtest(test_plugin test/plugin/test_plugin.cpp)
  target_link_libraries(test_plugin ispace_mapshare_slam ispace_mapshare_test_fixtures gtest_main)
  target_compile_definitions(test_plugin PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

  catkin_add_gtest(test_refine test/refine/test_global_search.cpp test/refine/test_joint_refinement.cpp
    test/refine/test_live_global_search.cpp test/refine/test_loop_closure.cpp
    test/refine/test_live_robot_fit.cpp test/refine/test_point_batch.cpp test/refine/test_robot_target.cpp
    test/refine/test_scan_localisation.cpp)
  target_link_libraries(test_refine ispace_mapshare_refine ispace_mapshare_test_fixtures Ceres::ceres
    gtest_main)

  catkin_add_gtest(test_slam test/slam/test_slam_engine.cpp test/slam/test_improved_proposal.cpp
    test/slam/test_rbpf_resampling.cpp)
  target_link_libraries(test_slam ispace_mapshare_slam ispace_mapshare_test_fixtures gtest_main)
  target_compile_definitions(test_slam PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

  # rostest: a small bag of the paper scenario, generated at test time.
  find_package(rostest REQUIRED)
  find_package(roslaunch REQUIRED)
  set(TEST_SIM_DIR ${CATKIN_DEVEL_PREFIX}/share/${PROJECT_NAME}/test_sim)
  add_custom_command(OUTPUT ${TEST_SIM_DIR}/scenario.bag
    COMMAND $<TARGET_FILE:mapshare_simulate> --scenario ${PROJECT_SOURCE_DIR}/config/scenarios/paper_corridor.yaml
            --seed 1 --robot-rate 10 --sensor-rate 5 --dropout 0.01 --out ${TEST_SIM_DIR} > /dev/null
    DEPENDS mapshare_simulate ${PROJECT_SOURCE_DIR}/config/scenarios/paper_corridor.yaml
    COMMENT "Simulating the paper scenario for the rostests")
  add_custom_command(OUTPUT ${TEST_SIM_DIR}/replay/calibration.yaml
    COMMAND $<TARGET_FILE:mapshare_replay> --bag ${TEST_SIM_DIR}/scenario.bag
            --sensors ${PROJECT_SOURCE_DIR}/test/fixtures/paper_sensors_with_phantoms.yaml
            --seed 1 --profile paper --no-figures --quiet --no-refine --no-robot-detection
            --out ${TEST_SIM_DIR}/replay
    DEPENDS mapshare_replay ${TEST_SIM_DIR}/scenario.bag
    COMMENT "Replaying the rostest bag with mapshare_replay as the nodes run by default (without the robot's detections): they must agree")
  add_custom_target(ispace_mapshare_test_bag DEPENDS ${TEST_SIM_DIR}/scenario.bag
    ${TEST_SIM_DIR}/replay/calibration.yaml)
  catkin_add_executable_with_gtest(test_paper_scenario_node test/ros/test_paper_scenario_node.cpp)
  target_link_libraries(test_paper_scenario_node ispace_mapshare_ros ispace_mapshare_eval ${GTEST_LIBRARIES})
  add_dependencies(test_paper_scenario_node ispace_mapshare_test_bag local_map_node_exe sensor_pose_node_exe slam_node_exe)
  # The nodes pass estimates to each other by messages: played faster than they compute (an
  # instrumented build is several times slower), they would use older estimates than the replay.
  # Half speed leaves them room while the rest of the suite loads both cores (at full speed,
  # ~refine put sensor 2 0.062-0.067 m off in 3 of about 12 runs of the whole suite; 0.005 m alone).
  if(CMAKE_CXX_FLAGS MATCHES "sanitize")
    set(ROSTEST_RATE 0.25)
  else()
    set(ROSTEST_RATE 0.5)
  endif()
  add_rostest(test/ros/paper_scenario.test ARGS dir:=${TEST_SIM_DIR} rate:=${ROSTEST_RATE}
    sensors:=${PROJECT_SOURCE_DIR}/test/fixtures/paper_sensors_with_phantoms.yaml DEPENDENCIES test_paper_scenario_node)
  # The same nodes at 4x (40 Hz robot laser): no scan dropped, no transform stamped twice.
  if(NOT CMAKE_CXX_FLAGS MATCHES "sanitize")
    add_rostest(test/ros/paper_scenario_fast.test ARGS dir:=${TEST_SIM_DIR}
      sensors:=${PROJECT_SOURCE_DIR}/test/fixtures/paper_sensors_with_phantoms.yaml
      DEPENDENCIES test_paper_scenario_node)
  endif()
  add_dependencies(tests ispace_mapshare_test_bag)
  roslaunch_add_file_check(launch/mapshare.launch USE_TEST_DEPENDENCIES sensors:=x)
  roslaunch_add_file_check(launch/sensor_unit.launch USE_TEST_DEPENDENCIES id:=0)
  roslaunch_add_file_check(launch/replay.launch USE_TEST_DEPENDENCIES bag:=x sensors:=x)
  roslaunch_add_file_check(launch/demo.launch USE_TEST_DEPENDENCIES)
  roslaunch_add_file_check(test/ros/paper_scenario.test USE_TEST_DEPENDENCIES dir:=x)
  roslaunch_add_file_check(test/ros/paper_scenario_fast.test USE_TEST_DEPENDENCIES dir:=x)

  catkin_add_gtest(test_conversions test/ros/test_conversions.cpp)
  target_link_libraries(test_conversions ispace_mapshare_ros ispace_mapshare_sim gtest_main)

  catkin_add_gtest(test_replay test/ros/test_replay.cpp)
  target_link_libraries(test_replay ispace_mapshare_tools gtest_main)
  target_compile_definitions(test_replay PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MAPSHARE_REPLAY="$<TARGET_FILE:mapshare_replay>")
  add_dependencies(test_replay mapshare_replay)

  catkin_add_gtest(test_simulated_bag test/ros/test_simulated_bag.cpp)
  target_link_libraries(test_simulated_bag ispace_mapshare_ros gtest_main)
  target_compile_definitions(test_simulated_bag PRIVATE
    ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MAPSHARE_SIMULATE="$<TARGET_FILE:mapshare_simulate>")
  add_dependencies(test_simulated_bag mapshare_simulate)
endif()
