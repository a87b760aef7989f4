<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flock_bringup</name>
  <version>0.2.0</version>
  <description>Bring-up of the simulated ROS 2 graph: one graph configuration (GraphConfig) and the one place that turns it into node command lines, process supervision, Fast DDS discovery settings, signals, the launch file.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>ld_flocking</exec_depend>
  <exec_depend>swarm_sim</exec_depend>
  <exec_depend>trial_manager</exec_depend>
  <exec_depend>overhead_tracker</exec_depend>
  <exec_depend>lab_view</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
