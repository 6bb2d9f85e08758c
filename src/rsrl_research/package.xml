<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsrl_research</name>
  <version>0.1.0</version>
  <description>rsrl research engine: batched in-process sweeps of the paper's protocol, claims report, figures (no rclpy).</description>
  <maintainer email="rsrl@example.org">rsrl developers</maintainer>
  <license>MIT</license>

  <exec_depend>rsrl_env_node</exec_depend>
  <exec_depend>rsrl_agent_node</exec_depend>
  <exec_depend>rsrl_eval_node</exec_depend>
  <exec_depend>rsrl_common</exec_depend>
  <exec_depend>rsrl_gym</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
