<?xml version="1.0"?>
<package format="3">
  <name>ispace_mapshare</name>
  <version>0.1.0</version>
  <description>
    Automatic calibration of the fixed 2D laser range finders of an intelligent space by map sharing
    with a mobile robot running grid-based FastSLAM (Hashikawa and Morioka, IJSSIS 2015): per-sensor
    particle filters, an MRPT RBPF plugin that adds the distributed-sensor likelihood to every robot
    particle, tf2 frames, rviz views and an offline bag replay.
  </description>
  <maintainer email="maintainers@ispace-mapshare.invalid">ispace_mapshare maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>roscpp</depend>
  <depend>rosbag</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_updater</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_geometry_msgs</depend>
  <depend>message_filters</depend>
  <depend>mrpt2</depend>
  <depend>eigen</depend>
  <depend>libopencv-dev</depend>
  <depend>yaml-cpp</depend>
  <depend>libceres-dev</depend>
  <depend>zlib</depend>

  <exec_depend>rviz</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rosunit</test_depend>
  <test_depend>roslaunch</test_depend>
  <test_depend>gtest</test_depend>
  <test_depend>rosbag</test_depend>

  <export>
  </export>
</package>
