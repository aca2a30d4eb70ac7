<?xml version="1.0"?>
<!-- One fixed sensor unit (run on that unit's computer, with ROS_MASTER_URI pointing at the
     robot's or a central master and ROS_IP set to this machine's address):
       roslaunch ispace_mapshare sensor_unit.launch id:=0
     Start the laser driver in the same namespace, e.g.
       ROS_NAMESPACE=sensor_0 rosrun urg_node urg_node _frame_id:=sensor_0 -->
<launch>
  <arg name="id" doc="sensor id, as in the sensors YAML"/>
  <arg name="ns" default="sensor_$(arg id)"/>
  <arg name="frame" default="sensor_$(arg id)"/>
  <arg name="scan_topic" default="scan" doc="relative to ns"/>
  <arg name="map_file" default="$(env HOME)/.ros/ispace_mapshare_local_map_$(arg id).bin"/>
  <arg name="max_range" default="5.0"/>
  <group ns="$(arg ns)">
    <node pkg="ispace_mapshare" type="local_map_node" name="local_map_node" output="screen">
      <param name="frame" value="$(arg frame)"/>
      <param name="max_range" value="$(arg max_range)"/>
      <param name="map_file" value="$(arg map_file)"/>
      <remap from="scan" to="$(arg scan_topic)"/>
    </node>
  </group>
</launch>
