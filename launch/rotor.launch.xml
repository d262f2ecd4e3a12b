<?xml version="1.0"?>
<!-- A four-bladed rotor: one estimator per blade (namespaces <rotor>/blade1 ... blade4),
     all on the rotor's one rotor-speed topic /<rotor>/rotor_speed, each with its own
     harmonic_load and outputs:
       ros2 launch rotor_pendulum_ros rotor.launch.xml rotor:=main_rotor
     Each include is in a group: ROS 2 includes are not scoped, and the group keeps one
     blade's arguments from leaking into the next. -->
<launch>
  <arg name="rotor" default="main_rotor" description="namespace of the rotor"/>
  <arg name="params_file" default="$(find-pkg-share rotor_pendulum_ros)/config/paper_table2_spherical.yaml"
       description="parameters file shared by the blades"/>
  <arg name="use_sim_time" default="false" description="take the time from /clock"/>
  <group>
    <include file="$(find-pkg-share rotor_pendulum_ros)/launch/estimator.launch.xml">
      <arg name="namespace" value="$(var rotor)/blade1"/>
      <arg name="params_file" value="$(var params_file)"/>
      <arg name="rotor_speed_topic" value="/$(var rotor)/rotor_speed"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
    </include>
  </group>
  <group>
    <include file="$(find-pkg-share rotor_pendulum_ros)/launch/estimator.launch.xml">
      <arg name="namespace" value="$(var rotor)/blade2"/>
      <arg name="params_file" value="$(var params_file)"/>
      <arg name="rotor_speed_topic" value="/$(var rotor)/rotor_speed"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
    </include>
  </group>
  <group>
    <include file="$(find-pkg-share rotor_pendulum_ros)/launch/estimator.launch.xml">
      <arg name="namespace" value="$(var rotor)/blade3"/>
      <arg name="params_file" value="$(var params_file)"/>
      <arg name="rotor_speed_topic" value="/$(var rotor)/rotor_speed"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
    </include>
  </group>
  <group>
    <include file="$(find-pkg-share rotor_pendulum_ros)/launch/estimator.launch.xml">
      <arg name="namespace" value="$(var rotor)/blade4"/>
      <arg name="params_file" value="$(var params_file)"/>
      <arg name="rotor_speed_topic" value="/$(var rotor)/rotor_speed"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
    </include>
  </group>
</launch>
