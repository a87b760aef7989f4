"""The LD node's ROS parameters, declared with descriptions and ranges (most are read-only: set at start)."""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from flocking_core.ld.params import PARAM_NAMES, LDParams
from flocking_ros.adapter import float_range, int_range, ld_descriptor, ld_ros_value, text
from flocking_ros.trial_tag import MAX_STAMP_SKEW

MAX_SENSING_AGE = 0.3  # s: default age of the freshest sensing beyond which the base is stopped
LATE_JOIN_CYCLES = 20  # a first sensing of a running trial numbered above this: the node joined late (held)


def declare_parameters(node: Node, robot_id: int, robot_model: str) -> None:
    """Declare the parameters of robot ``robot_id``'s LD node (``robot_model``: the default model)."""
    node.declare_parameter("robot_id", robot_id, ParameterDescriptor(
        description="index of this robot in the swarm (namespace /robot_<robot_id>)", read_only=True))
    node.declare_parameter("robot_model", robot_model, text(
        "robot model name or YAML path (IR layout, wheel limits, base)", read_only=True))
    node.declare_parameter("controller", "ld", text(
        "control law: ld, or centring (LD without the dCoM term)", read_only=True))
    node.declare_parameter("base", "", text(
        "how the base takes commands: wheels (WheelSpeeds on cmd_wheels), twist (Twist on cmd_vel), "
        "or '' for the robot model's", read_only=True))
    node.declare_parameter("max_sensing_age", MAX_SENSING_AGE, float_range(
        "s (wall clock): stop the base when the freshest range_bearing is older; also the deadline "
        "requested from the sensing publishers", 0.02, 10.0, read_only=True))
    node.declare_parameter("companion_wait", 0.0, float_range(
        "s: 0 = act only when all four inputs of a cycle share a stamp (lockstep); > 0 = act at most this "
        "long after a new range_bearing, with the freshest other inputs (real time, lossy link)",
        0.0, 1.0, read_only=True))
    node.declare_parameter("status_period", 1.0, float_range(
        "s (wall clock): period of RobotStatus on status (also sent on every state change)",
        0.05, 60.0, read_only=True))
    node.declare_parameter("max_stamp_skew", MAX_STAMP_SKEW, float_range(
        "s: refuse (and count) sensing stamped further than this from this node's clock, either way (a stray "
        "publisher, a replayed bag); clocks of robot and workstation must agree this well", 0.1, 1e6,
        read_only=True))
    node.declare_parameter("late_join_cycles", LATE_JOIN_CYCLES, int_range(
        "a node whose first sensing of a running trial is numbered above this joined late (its process "
        "restarted mid-trial): held at zero until the next trial", 0, 1_000_000, read_only=True))
    defaults = LDParams.default()
    for name in PARAM_NAMES:
        node.declare_parameter(name, ld_ros_value(name, getattr(defaults, name)), ld_descriptor(name))
