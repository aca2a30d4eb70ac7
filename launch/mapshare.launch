<?xml version="1.0"?>
<!-- The robot side on a real Pioneer + Hokuyo: SLAM with the distributed-sensor term and the
     companion node that estimates the fixed sensors. Start your drivers first, e.g.
       rosrun rosaria RosAria  (or p2os_driver p2os_driver)   -> odom -> base_link
       rosrun urg_node urg_node _frame_id:=laser               -> scan (frame laser)
       rosrun tf2_ros static_transform_publisher 0.15 0 0.2 0 0 0 1 base_link laser -->
<launch>
  <arg name="sensors" doc="sensors YAML (ids, frames, scan topics, initial guesses)"/>
  <arg name="profile" default="real" doc="real (full laser range) | paper (the paper's 5 m, 100 mm cells): config/PROFILE.ini + config/PROFILE.yaml"/>
  <arg name="config" default="$(find ispace_mapshare)/config/$(arg profile).ini" doc="MRPT RBPF ini (overrides the profile's)"/>
  <arg name="params" default="$(find ispace_mapshare)/config/$(arg profile).yaml" doc="node parameters (override the profile's)"/>
  <arg name="scan_topic" default="scan"/>
  <arg name="map_frame" default="map"/>
  <arg name="odom_frame" default="odom"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="mode" default="proposed" doc="proposed | count_only | none"/>
  <arg name="local_maps" default="scans" doc="scans: build local maps from the sensors' scans here; topics: use each unit's local_map_data (LocalMapData)"/>
  <arg name="output_dir" default="$(env HOME)/.ros/ispace_mapshare" doc="where save_calibration writes"/>
  <arg name="seed" default="1"/>
  <arg name="rviz" default="false"/>

  <node pkg="ispace_mapshare" type="mapshare_slam_node" name="mapshare_slam_node" output="screen">
    <rosparam command="load" file="$(arg params)"/>
    <param name="config" value="$(arg config)"/>
    <param name="sensors_file" value="$(arg sensors)" unless="$(eval mode == 'none')"/>
    <param name="distributed_sensor_term" value="$(eval mode != 'none')"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="seed" value="$(arg seed)"/>
    <remap from="scan" to="$(arg scan_topic)"/>
  </node>

  <node pkg="ispace_mapshare" type="sensor_pose_node" name="sensor_pose_node" output="screen">
    <rosparam command="load" file="$(arg params)"/>
    <param name="config" value="$(arg config)"/>
    <param name="sensors_file" value="$(arg sensors)"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="local_maps" value="$(arg local_maps)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="output_dir" value="$(arg output_dir)"/>
    <param name="seed" value="$(arg seed)"/>
    <remap from="scan" to="$(arg scan_topic)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find ispace_mapshare)/rviz/mapshare.rviz"/>
</launch>
