<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flocking_core</name>
  <version>0.2.0</version>
  <description>ROS-free cores of the LD flocking stack: the LD law and robot model, worlds, geometry and sensing emulation, physics backends (batch, pybullet), the task rules and cost with one trial loop (batch engine and stepped trial), and the off-line optimiser.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pybullet</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
