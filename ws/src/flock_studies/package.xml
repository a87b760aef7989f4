<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flock_studies</name>
  <version>0.2.0</version>
  <description>Studies: the paper's findings on stored runs, fidelity of the batch engine against pybullet and the lab, the real-robot protocol, the graph at scale; each is flock study NAME.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flock_bench</exec_depend>
  <exec_depend>flock_bringup</exec_depend>
  <exec_depend>flocking_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
