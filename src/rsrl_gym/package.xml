<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsrl_gym</name>
  <version>0.1.0</version>
  <description>The rsrl env node as a Gymnasium environment: any Gymnasium agent trains over ROS topics.</description>
  <maintainer email="rsrl@example.org">rsrl developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rsrl_common</exec_depend>
  <exec_depend>rsrl_env_node</exec_depend>
  <exec_depend>rsrl_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-gymnasium</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
