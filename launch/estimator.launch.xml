<?xml version="1.0"?>
<!-- One rotor_vibration_estimator for one blade, in its own namespace.
     ros2 launch rotor_pendulum_ros estimator.launch.xml namespace:=rotor/blade1 \
         params_file:=/path/to/blade.yaml record_path:=/data/blade1_bag
     The node's relative topics move into the namespace; rotor_speed_topic lets all the
     blades of a rotor share one rotor-speed topic. -->
<launch>
  <arg name="namespace" default="blade1" description="namespace of this blade's estimator"/>
  <arg name="node_name" default="rotor_vibration_estimator" description="node name inside the namespace"/>
  <arg name="params_file" default="$(find-pkg-share rotor_pendulum_ros)/config/paper_table2_spherical.yaml"
       description="ROS 2 parameters file of the blade and its absorbers"/>
  <arg name="record_path" default="" description="rosbag2 (MCAP) folder to record to; empty: no recording"/>
  <arg name="rotor_speed_topic" default="rotor_speed" description="topic of the rotor speed (JointState)"/>
  <arg name="use_sim_time" default="false" description="take the time from /clock"/>
  <group>
    <push-ros-namespace namespace="$(var namespace)"/>
    <node pkg="rotor_pendulum_ros" exec="estimator" name="$(var node_name)" output="screen">
      <param from="$(var params_file)"/>
      <param name="record_path" value="$(var record_path)"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
      <remap from="rotor_speed" to="$(var rotor_speed_topic)"/>
    </node>
  </group>
</launch>
