"""The simulated swarm, as ``flock up`` brings it up: simulator, trial manager, all LD nodes.

Three processes: ``swarm_sim``, ``trial_manager`` and one ``ld_node`` process hosting every robot's
node (``/robot_<k>/ld_node``); every node follows ``/clock`` (use_sim_time). Needs a full ROS 2 install
with ``launch``/``launch_ros`` (the PyPI wheels this project uses have neither: use ``flock up``).

    ros2 launch flock_bringup swarm.launch.py robots:=10 world:=obs1 backend:=pybullet
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context)
             for name in ("robots", "world", "backend", "mode", "dt", "watchdog_timeout", "record_dir", "worlds_dir")}
    robots = int(value["robots"])
    if robots == 0:
        from flocking_core.world.layout import load_world

        robots = load_world(value["world"]).robots
    dt = float(value["dt"])
    sim = {"use_sim_time": True, "world": value["world"], "robots": robots, "backend": value["backend"],
           "mode": value["mode"], "dt": dt, "watchdog_timeout": float(value["watchdog_timeout"])}
    from flock_bringup.graph_config import manager_worlds

    manager = {"use_sim_time": True, **manager_worlds(value["world"], value["worlds_dir"]), "robots": robots,
               "dt": dt, "record_dir": value["record_dir"]}
    return [
        Node(package="swarm_sim", executable="swarm_sim", parameters=[sim], output="screen"),
        Node(package="trial_manager", executable="trial_manager", parameters=[manager], output="screen"),
        Node(package="ld_flocking", executable="ld_node", arguments=["--robots", str(robots)],
             parameters=[{"use_sim_time": True}], output="screen"),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("robots", default_value="0", description="robots in the graph (0 = the world's count)"),
        DeclareLaunchArgument("world", default_value="obs1", description="world name or YAML path"),
        DeclareLaunchArgument("backend", default_value="batch", description="physics backend: batch or pybullet"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep or realtime"),
        DeclareLaunchArgument("dt", default_value="0.1", description="sensory cycle (s)"),
        DeclareLaunchArgument("watchdog_timeout", default_value="2.0",
                              description="stop a robot whose command is this many wall seconds late"),
        DeclareLaunchArgument("record_dir", default_value="",
                              description="record each trial as an MCAP bag here ('' = none)"),
        DeclareLaunchArgument("worlds_dir", default_value="",
                              description="world files goals may name ('' = the folder of a world file, else none)"),
        OpaqueFunction(function=_nodes),
    ])
