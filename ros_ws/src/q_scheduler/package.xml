<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>q_scheduler</name>
  <version>0.1.0</version>
  <description>q_scheduler_node: chooses and publishes controller gains at every bound of the hopper.</description>
  <maintainer email="maintainers@hopper-gains.dev">Hopper gain scheduling maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>hopper_core</exec_depend>
  <exec_depend>hopper_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
