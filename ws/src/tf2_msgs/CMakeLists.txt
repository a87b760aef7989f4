cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# Only tf2_msgs/msg/TFMessage (the /tf and /tf_static message), with the upstream geometry2
# definition unchanged, so its type name and type hash match a full ROS 2 Jazzy install: RViz,
# Foxglove and `ros2 topic echo /tf` elsewhere understand it. The PyPI wheels ship no tf2_msgs.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
