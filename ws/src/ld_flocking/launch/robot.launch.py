"""One robot's LD node (namespace /robot_<robot_id>), as it runs on a real robot's computer.

Needs a full ROS 2 install with ``launch``/``launch_ros`` (not available from the PyPI wheels).

    ros2 launch ld_flocking robot.launch.py robot_id:=3 use_sim_time:=false
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("robot_id", default_value="0", description="index of this robot"),
        DeclareLaunchArgument("use_sim_time", default_value="true", description="follow /clock (simulation)"),
        Node(package="ld_flocking", executable="ld_node", arguments=["--robot", LaunchConfiguration("robot_id")],
             parameters=[{"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}],
             output="screen"),
    ])
