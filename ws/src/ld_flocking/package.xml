<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ld_flocking</name>
  <version>0.2.0</version>
  <description>The robot side: one robot's leaderless distributed (LD) flocking controller as a ROS 2 node (namespace /robot_K).</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>flocking_interfaces</exec_depend>
  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
