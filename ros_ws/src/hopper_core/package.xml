<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hopper_core</name>
  <version>0.1.0</version>
  <description>Pure-Python core of the Raibert hopper gain scheduler: robot model, PyBullet simulation,
    Raibert controller, reward, episodes, evaluation and learning (RBF Q-function, batch and online
    Q-learning, the CMA-ES tuner of the best fixed gains). Imports no ROS.</description>
  <maintainer email="maintainers@hopper-gains.dev">Hopper gain scheduling maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip only (no rosdep key): pybullet, cma; requirements.txt pins them -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
