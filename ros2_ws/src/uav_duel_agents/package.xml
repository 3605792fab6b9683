<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_duel_agents</name>
  <version>0.1.0</version>
  <description>Decentralised uav-duel actors: one agent node per UAV, policy files, swarm launcher.</description>
  <maintainer email="dev@uav-duel.org">uav-duel developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>uav_duel_msgs</exec_depend>
  <exec_depend>uav_duel_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- from pip (setup/requirements.txt; rosdep has no key for it): safetensors -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
