<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rotor_pendulum_ros</name>
  <version>0.1.0</version>
  <description>
    Vibration of rotor blades with pendulum absorbers (Murthy and Hammond 1981): coupled
    flap/lag/torsion transfer matrices, natural modes, fan diagrams and forced harmonic
    root loads, with a ROS 2 node that estimates them at the current rotor speed.
  </description>
  <maintainer email="maintainers@rotor-pendulum.example.org">rotor_pendulum_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the node imports -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Python libraries (rosdep keys of ros/rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- mcap (>= 1.6: record_path, replay, reindex): rosdistro has no key for it; this
       package defines one in requirements/rosdep.yaml (register it, or skip the key and
       pip install 'mcap>=1.6,<2'); see docs/node.md, Deployment -->
  <exec_depend>python3-mcap-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>rosgraph_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
