<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_duel_learner</name>
  <version>0.1.0</version>
  <description>uav-duel learners (MADDPG, Critic-, Meta-, CM-MADDPG), headless trainer and the central learner node.</description>
  <maintainer email="dev@uav-duel.org">uav-duel developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>uav_duel_msgs</exec_depend>
  <exec_depend>uav_duel_sim</exec_depend>
  <exec_depend>uav_duel_agents</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- from pip (setup/requirements.txt): torch (CPU build), safetensors, tensorboard -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
