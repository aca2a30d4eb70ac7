<?xml version="1.0"?>
<!-- The simulated paper scenario end to end through the nodes. Generate the bag first with
     scripts/demo (or mapshare_simulate), then:
       roslaunch ispace_mapshare demo.launch rviz:=true -->
<launch>
  <arg name="dir" default="$(find ispace_mapshare)/out/demo/sim" doc="where scripts/demo wrote the simulation"/>
  <arg name="rviz" default="false"/>
  <arg name="rate" default="1.0"/>
  <include file="$(find ispace_mapshare)/launch/replay.launch">
    <arg name="bag" value="$(arg dir)/scenario.bag"/>
    <arg name="sensors" value="$(arg dir)/sensors.yaml"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="rate" value="$(arg rate)"/>
    <arg name="profile" value="paper"/>
  </include>
</launch>
