<?xml version="1.0"?>
<!-- Replays a recording through the nodes, on simulated time:
       roslaunch ispace_mapshare replay.launch bag:=/tmp/sim/scenario.bag sensors:=/tmp/sim/sensors.yaml rviz:=true
     (mapshare_replay does the same offline, as fast as the CPU allows). -->
<launch>
  <arg name="bag" doc="the bag to play (with /scan, /tf, /tf_static and the sensors' scans)"/>
  <arg name="sensors" doc="sensors YAML"/>
  <arg name="rate" default="1.0"/>
  <arg name="start_delay" default="2.0" doc="seconds before playing, so the nodes are up"/>
  <arg name="rviz" default="false"/>
  <arg name="mode" default="proposed"/>
  <arg name="profile" default="real" doc="real | paper (config/PROFILE.ini + .yaml)"/>
  <arg name="output_dir" default="$(env HOME)/.ros/ispace_mapshare"/>
  <param name="/use_sim_time" value="true"/>
  <include file="$(find ispace_mapshare)/launch/mapshare.launch">
    <arg name="sensors" value="$(arg sensors)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="profile" value="$(arg profile)"/>
    <arg name="output_dir" value="$(arg output_dir)"/>
  </include>
  <node pkg="rosbag" type="play" name="player" args="--clock --delay=$(arg start_delay) -r $(arg rate) $(arg bag)" output="log"/>
</launch>
