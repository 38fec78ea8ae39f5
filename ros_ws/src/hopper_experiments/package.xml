<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_experiments</name>
  <version>0.1.0</version>
  <description>Experiments on hopper_core: the report's batch Q-learning reproduction with baselines and
    confidence intervals, adaptation under wear, statistics, pictures, a GIF renderer and a gymnasium
    environment. Imports no ROS.</description>
  <maintainer email="maintainers@hopper-gains.dev">Hopper gain scheduling maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hopper_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip only (no rosdep key): gymnasium, cma (through hopper_core's tuner); requirements.txt pins them -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
