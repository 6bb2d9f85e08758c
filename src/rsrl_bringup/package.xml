<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsrl_bringup</name>
  <version>0.1.0</version>
  <description>rsrl bringup: the rsrl command line (launch the node graph, batched sweeps, Rerun replay), launch files and configs.</description>
  <maintainer email="rsrl@example.org">rsrl developers</maintainer>
  <license>MIT</license>

  <exec_depend>rsrl_env_node</exec_depend>
  <exec_depend>rsrl_agent_node</exec_depend>
  <exec_depend>rsrl_eval_node</exec_depend>
  <exec_depend>rsrl_research</exec_depend>
  <exec_depend>rsrl_common</exec_depend>
  <exec_depend>rsrl_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
