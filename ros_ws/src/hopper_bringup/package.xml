<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_bringup</name>
  <version>0.1.0</version>
  <description>Configuration of the hopper graph and the hopper command: launch the three nodes, run the demo,
    inspect topics, nodes and parameters.</description>
  <maintainer email="maintainers@hopper-gains.dev">Hopper gain scheduling maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>hopper_ros</exec_depend>
  <exec_depend>hopper_sim</exec_depend>
  <exec_depend>raibert_controller</exec_depend>
  <exec_depend>q_scheduler</exec_depend>
  <exec_depend>hopper_core</exec_depend>
  <exec_depend>hopper_experiments</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <!-- launch/hopper.launch.py, on a full ROS 2 install -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
