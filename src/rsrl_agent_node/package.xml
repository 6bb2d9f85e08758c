<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsrl_agent_node</name>
  <version>0.1.0</version>
  <description>rsrl agent node: online R-REINFORCE / R-AC (and their risk-neutral counterparts) over topics.</description>
  <maintainer email="rsrl@example.org">rsrl developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rsrl_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rsrl_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <!-- policy_node: Stable-Baselines3 models (optional for the other policy kinds) -->
  <exec_depend>python3-stable-baselines3</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
