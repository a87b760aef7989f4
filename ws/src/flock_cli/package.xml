<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flock_cli</name>
  <version>0.2.0</version>
  <description>The flock command line: batch trials, graph bring-up (flock up, run-trial), benchmarks, the optimiser's commands and the studies (fidelity, real-robot protocol).</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>ld_flocking</exec_depend>
  <exec_depend>swarm_sim</exec_depend>
  <exec_depend>trial_manager</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
