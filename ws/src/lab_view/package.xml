<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lab_view</name>
  <version>0.2.0</version>
  <description>A live view of the lab: TF of every seen robot (world -> robot_k/base_link), RViz markers of the arena and the robots (working, failed, not seen) on /lab/markers, and optionally a Foxglove WebSocket server with the scene, the annotated camera image, the trial status and the tracks.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>flocking_interfaces</exec_depend>
  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
