<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>overhead_tracker</name>
  <version>0.2.0</version>
  <description>The overhead camera tracker node: subscribes to camera images (or reads a cv2.VideoCapture source), tracks the robots by position (or ArUco id), and publishes the tracked poses and every robot's emulated sensing on the same topics as the simulator node.</description>
  <maintainer email="maintainers@ld-flocking.org">LD Flocking Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>flocking_interfaces</exec_depend>
  <exec_depend>flocking_core</exec_depend>
  <exec_depend>flocking_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
