"""The lab view node's ROS parameters, with descriptions and ranges (all read at start-up)."""
from __future__ import annotations

from rclpy.node import Node

from flocking_ros.adapter import ROBOT_POSES, float_range, int_range, text


def declare_parameters(node: Node) -> None:
    """Declare the view's parameters on ``node``."""
    node.declare_parameter("world", "obs1", text("world name or YAML path (arena, A, B, obstacles)", read_only=True))
    node.declare_parameter("robots", 0, int_range("robots shown (0 = the world's count)", 0, 200, read_only=True))
    node.declare_parameter("robot_model", "moorebot", text("robot model name or YAML path (disc radius)",
                                                           read_only=True))
    node.declare_parameter("pose_topic", ROBOT_POSES, text(
        "PoseArray of every robot's pose, frame world, robot k = pose k, a NaN row = not seen", read_only=True))
    node.declare_parameter("foxglove", False, text("serve a live Foxglove view over WebSocket", read_only=True))
    node.declare_parameter("foxglove_host", "127.0.0.1", text("address the Foxglove server binds (0.0.0.0 = all)",
                                                              read_only=True))
    node.declare_parameter("foxglove_port", 8765, int_range("Foxglove server port (0 = pick a free one, logged)",
                                                            0, 65535, read_only=True))
    node.declare_parameter("rate", 10.0, float_range("robot markers and Foxglove scene published per second (Hz)",
                                                     0.1, 100.0, read_only=True))
