"""The simulator node alone (physics backend + overhead-tracker emulation, publishes /clock).

Needs a full ROS 2 install with ``launch``/``launch_ros`` (not available from the PyPI wheels).

    ros2 launch swarm_sim sim.launch.py world:=obs2 backend:=pybullet mode:=realtime
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    args = [("world", "obs1", "world name or YAML path"), ("robots", "0", "robots (0 = the world's count)"),
            ("backend", "batch", "physics backend: batch or pybullet"), ("mode", "lockstep", "lockstep or realtime"),
            ("dt", "0.1", "sensory cycle (s)"), ("watchdog_timeout", "2.0", "watchdog (wall s)")]
    types = {"world": str, "robots": int, "backend": str, "mode": str, "dt": float, "watchdog_timeout": float}
    params = {name: ParameterValue(LaunchConfiguration(name), value_type=types[name]) for name, _, _ in args}
    params["use_sim_time"] = True
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text) for name, default, text in args]
        + [Node(package="swarm_sim", executable="swarm_sim", parameters=[params], output="screen")])
