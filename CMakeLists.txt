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

find_package(catkin REQUIRED COMPONENTS
  roscpp rosbag std_msgs std_srvs geometry_msgs sensor_msgs nav_msgs visualization_msgs
  tf2 tf2_ros tf2_geometry_msgs message_filters message_generation)
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(mrpt-maps REQUIRED)
find_package(mrpt-slam REQUIRED)
find_package(mrpt-ros1bridge REQUIRED)

add_message_files(FILES SensorEstimate.msg SensorEstimateArray.msg)
add_service_files(FILES ResetSensor.srv)
generate_messages(DEPENDENCIES std_msgs geometry_msgs)

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES ispace_mapshare_core ispace_mapshare_mrpt_plugin ispace_mapshare_slam ispace_mapshare_ros
  CATKIN_DEPENDS roscpp std_msgs geometry_msgs sensor_msgs nav_msgs message_runtime
  DEPENDS EIGEN3)

# ---------------------------------------------------------------------------------------------
# ROS-free core: MRPT + Eigen (+ OpenCV for report images), time is double.
add_library(ispace_mapshare_core
  src/core/laser_scan.cpp
  src/core/local_map.cpp
  src/core/local_map_builder.cpp
  src/core/slope_comparison.cpp
  src/core/cell_correspondence.cpp
  src/core/scan_alignment.cpp
  src/core/sensor_pose_filter.cpp
  src/core/calibration.cpp
  src/core/world.cpp
  src/core/yaml_util.cpp
  src/core/scenario.cpp
  src/core/distributed_sensor_term.cpp
  src/core/map_sharing.cpp
  src/core/evaluation.cpp
  src/core/sensor.cpp
  src/core/map_io.cpp
  src/core/trajectory_io.cpp
)
target_include_directories(ispace_mapshare_core PUBLIC include ${EIGEN3_INCLUDE_DIR})
target_link_libraries(ispace_mapshare_core PUBLIC yaml-cpp)

target_link_libraries(ispace_mapshare_core PUBLIC opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(ispace_mapshare_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

target_sources(ispace_mapshare_core PRIVATE src/core/grid_map.cpp)

# Guards around MRPT's map registry (no plugin inside: tests use it to prove the named error).
add_library(ispace_mapshare_mrpt_registry src/core/mrpt_map_registry.cpp)
target_include_directories(ispace_mapshare_mrpt_registry PUBLIC include)
target_link_libraries(ispace_mapshare_mrpt_registry PUBLIC mrpt::maps mrpt::obs mrpt::system mrpt::config)
target_compile_definitions(ispace_mapshare_mrpt_registry PRIVATE
  ISPACE_MAPSHARE_PLUGIN_PATH="${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_LIB_DESTINATION}/libispace_mapshare_mrpt_plugin.so")

# ---------------------------------------------------------------------------------------------
# The MRPT plugin: map type + observation type adding the distributed-sensor term to the RBPF.
add_library(ispace_mapshare_mrpt_plugin SHARED plugins/src/distributed_sensors_plugin.cpp)
target_include_directories(ispace_mapshare_mrpt_plugin PUBLIC plugins/include include)
target_link_libraries(ispace_mapshare_mrpt_plugin PUBLIC ispace_mapshare_core mrpt::maps mrpt::obs mrpt::opengl)

# SLAM engine around MRPT's CMetricMapBuilderRBPF (ROS-free, used by node and replay).
add_library(ispace_mapshare_slam src/core/slam_engine.cpp)
target_include_directories(ispace_mapshare_slam PUBLIC include plugins/include)
target_link_libraries(ispace_mapshare_slam PUBLIC ispace_mapshare_core ispace_mapshare_mrpt_plugin
  ispace_mapshare_mrpt_registry mrpt::slam mrpt::maps mrpt::obs)

# ---------------------------------------------------------------------------------------------
# ROS layer: conversions, tools, nodes (thin shells around the core).
add_library(ispace_mapshare_ros
  src/ros/conversions.cpp
  src/ros/simulate_tool.cpp
)
target_include_directories(ispace_mapshare_ros PUBLIC include ${catkin_INCLUDE_DIRS})
target_link_libraries(ispace_mapshare_ros PUBLIC ispace_mapshare_core ${catkin_LIBRARIES})
add_dependencies(ispace_mapshare_ros ${PROJECT_NAME}_generate_messages_cpp)

target_sources(ispace_mapshare_ros PRIVATE src/ros/replay_tool.cpp src/ros/node_common.cpp
  src/ros/local_map_node.cpp src/ros/sensor_pose_node.cpp src/ros/slam_node.cpp)
target_link_libraries(ispace_mapshare_ros PUBLIC ispace_mapshare_slam)
target_compile_definitions(ispace_mapshare_ros PRIVATE ISPACE_MAPSHARE_SHARE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(mapshare_replay src/tools/replay_main.cpp)
target_link_libraries(mapshare_replay ispace_mapshare_ros)

foreach(node local_map_node sensor_pose_node slam_node)
  add_executable(${node}_exe src/tools/${node}_main.cpp)
  target_link_libraries(${node}_exe ispace_mapshare_ros)
endforeach()
set_target_properties(local_map_node_exe PROPERTIES OUTPUT_NAME local_map_node)
set_target_properties(sensor_pose_node_exe PROPERTIES OUTPUT_NAME sensor_pose_node)
set_target_properties(slam_node_exe PROPERTIES OUTPUT_NAME mapshare_slam_node)

add_executable(mapshare_simulate src/tools/simulate_main.cpp)
target_link_libraries(mapshare_simulate ispace_mapshare_ros)

install(TARGETS ispace_mapshare_core ispace_mapshare_mrpt_registry ispace_mapshare_mrpt_plugin ispace_mapshare_slam ispace_mapshare_ros mapshare_simulate mapshare_replay
  local_map_node_exe sensor_pose_node_exe slam_node_exe
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY include/${PROJECT_NAME}/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION})
install(DIRECTORY config launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

# ---------------------------------------------------------------------------------------------
# Tests
if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_core
    test/core/test_laser_scan.cpp
    test/core/test_local_map.cpp
    test/core/test_slope_comparison.cpp
    test/core/test_cell_correspondence.cpp
    test/core/test_sensor_pose_filter.cpp
    test/core/test_calibration.cpp
    test/core/test_scenario.cpp
    test/core/test_map_sharing.cpp
    src/tools/synthetic_scene.cpp)
  target_compile_definitions(test_core PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_core PRIVATE src/tools test/core)
  target_link_libraries(test_core ispace_mapshare_core gtest_main)

  catkin_add_gtest(test_plugin_loading test/plugin/test_plugin_loading.cpp)
  target_link_libraries(test_plugin_loading ispace_mapshare_mrpt_registry gtest_main)
  target_compile_definitions(test_plugin_loading PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(test_plugin_loading ispace_mapshare_mrpt_plugin)

  catkin_add_gtest(test_plugin test/plugin/test_plugin.cpp test/plugin/test_slam_engine.cpp src/tools/synthetic_scene.cpp)
  target_include_directories(test_plugin PRIVATE src/tools)
  target_link_libraries(test_plugin ispace_mapshare_slam gtest_main)
  target_compile_definitions(test_plugin PRIVATE ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

  # rostest: a small bag of the paper scenario, generated at test time.
  find_package(rostest REQUIRED)
  find_package(roslaunch REQUIRED)
  set(TEST_SIM_DIR ${CATKIN_DEVEL_PREFIX}/share/${PROJECT_NAME}/test_sim)
  add_custom_command(OUTPUT ${TEST_SIM_DIR}/scenario.bag
    COMMAND $<TARGET_FILE:mapshare_simulate> --scenario ${PROJECT_SOURCE_DIR}/config/scenarios/paper_corridor.yaml
            --seed 1 --robot-rate 10 --sensor-rate 5 --dropout 0.01 --out ${TEST_SIM_DIR} > /dev/null
    DEPENDS mapshare_simulate ${PROJECT_SOURCE_DIR}/config/scenarios/paper_corridor.yaml
    COMMENT "Simulating the paper scenario for the rostests")
  add_custom_target(ispace_mapshare_test_bag DEPENDS ${TEST_SIM_DIR}/scenario.bag)
  catkin_add_executable_with_gtest(test_paper_scenario_node test/ros/test_paper_scenario_node.cpp)
  target_link_libraries(test_paper_scenario_node ispace_mapshare_ros ${GTEST_LIBRARIES})
  add_dependencies(test_paper_scenario_node ispace_mapshare_test_bag local_map_node_exe sensor_pose_node_exe slam_node_exe)
  add_rostest(test/ros/paper_scenario.test ARGS dir:=${TEST_SIM_DIR}
    sensors:=${PROJECT_SOURCE_DIR}/test/data/paper_sensors_with_phantoms.yaml DEPENDENCIES test_paper_scenario_node)
  add_dependencies(tests ispace_mapshare_test_bag)
  roslaunch_add_file_check(launch/mapshare.launch USE_TEST_DEPENDENCIES sensors:=x)
  roslaunch_add_file_check(launch/sensor_unit.launch USE_TEST_DEPENDENCIES id:=0)
  roslaunch_add_file_check(launch/replay.launch USE_TEST_DEPENDENCIES bag:=x sensors:=x)
  roslaunch_add_file_check(launch/demo.launch USE_TEST_DEPENDENCIES)
  roslaunch_add_file_check(test/ros/paper_scenario.test USE_TEST_DEPENDENCIES dir:=x)

  catkin_add_gtest(test_conversions test/ros/test_conversions.cpp)
  target_link_libraries(test_conversions ispace_mapshare_ros gtest_main)

  catkin_add_gtest(test_simulated_bag test/ros/test_simulated_bag.cpp)
  target_link_libraries(test_simulated_bag ispace_mapshare_ros gtest_main)
  target_compile_definitions(test_simulated_bag PRIVATE
    ISPACE_MAPSHARE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MAPSHARE_SIMULATE="$<TARGET_FILE:mapshare_simulate>")
  add_dependencies(test_simulated_bag mapshare_simulate)
endif()
