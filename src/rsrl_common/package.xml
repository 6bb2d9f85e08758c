<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rsrl_common</name>
  <version>0.1.0</version>
  <description>What the rsrl nodes share: topic names, QoS and parameter helpers.</description>
  <maintainer email="rsrl@example.org">rsrl developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
