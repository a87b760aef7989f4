<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flock_bench</name>
  <version>0.2.0</version>
  <description>Benchmarks: the batch engine, the optimiser, the ROS graph, the tracker, markers, repositioning, scale, containers, the emulated LAN and Scouts; each prints its figures as one JSON line.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flock_bringup</exec_depend>
  <exec_depend>flock_testbeds</exec_depend>
  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>trial_manager</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
