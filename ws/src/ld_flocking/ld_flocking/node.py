"""``ld_node``: the LD controller of one robot as a ROS 2 node (namespace ``/robot_<k>``).

Subscribes (sensor QoS) to ``range_bearing``, ``goal_bearing``, ``ir`` and ``odom``; when all four
inputs of one sensory cycle (same header stamp) have arrived it calls the core controller
(``ld_flocking.controller.RobotController``, i.e. ``ld_flocking.law.ld_step``) once and publishes
``cmd_wheels``. Bearings are used as the unit vectors the message carries, or as cos/sin of the angles when it
carries angles only.
Told it has failed (``/trial/failures`` naming its robot) it commands zero until the next trial
starts (a ``range_bearing`` message with ``cycle == 0``). A repeated cycle (the simulator re-sent
late inputs) is answered with the same command again, without advancing the controller state.

The 8 LD parameters are ROS parameters (``V``, ``N``, ``C``, ``M``, ``K0``, ``K1``, ``K2``, ``P``) with
descriptions and ranges from ``ld_flocking.params``; an out-of-range or non-finite value is refused
with a reason and the old value is kept.

``ld_node --robots 10`` hosts robots 0..9 as ten nodes in one process and one executor (Fast DDS
copes badly with one process per robot); ``ld_node --robot 3`` runs a single robot, as on a real
robot's computer.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from flocking_interfaces.msg import FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray, WheelSpeeds

from .controller import RobotController
from .robot import load_robot
from .spin import spin_nodes
from .params import PARAM_BOUNDS, PARAM_DESCRIPTIONS, PARAM_NAMES, LDParams, ParameterError, validate_value

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# No QoS-event handlers: each one is a waitable that the rclpy executor rebuilds on every wait.
QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def parameter_descriptor(name: str) -> ParameterDescriptor:
    """The ROS descriptor of LD parameter ``name``: description and range from ld_flocking.params."""
    low, high = PARAM_BOUNDS[name]
    if name == "N":
        return ParameterDescriptor(description=PARAM_DESCRIPTIONS[name],
                                   integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
    return ParameterDescriptor(description=PARAM_DESCRIPTIONS[name],
                               floating_point_range=[FloatingPointRange(from_value=low, to_value=high)])


class LDNode(Node):
    """One robot's LD controller; see the module docstring."""

    def __init__(self, robot_id: int, robot_model: str = "moorebot", **kwargs) -> None:
        super().__init__("ld_node", namespace=f"/robot_{robot_id}", **kwargs)
        self.robot_id = robot_id
        self.declare_parameter("robot_id", robot_id, ParameterDescriptor(
            description="index of this robot in the swarm (namespace /robot_<robot_id>)", read_only=True))
        self.declare_parameter("robot_model", robot_model, ParameterDescriptor(
            description="robot model name or YAML path (IR layout, wheel limits)", read_only=True))
        self.declare_parameter("controller", "ld", ParameterDescriptor(
            description="control law: ld, or centring (LD without the dCoM term)", read_only=True))
        defaults = LDParams.default()
        for name in PARAM_NAMES:
            value = getattr(defaults, name)
            self.declare_parameter(name, int(value) if name == "N" else float(value), parameter_descriptor(name))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.params = LDParams.from_mapping({name: self.get_parameter(name).value for name in PARAM_NAMES}).as_array()

        model = load_robot(self.get_parameter("robot_model").value)
        self.controller = RobotController(model, self.get_parameter("controller").value)
        # Warm up (numba dispatch, first-call costs) so that the first cycle of a trial is not late.
        ir = np.full(len(model.ir_angles), model.ir_max_range)
        self.controller.command(self.params, np.ones(1), np.ones(1), np.zeros(1), 1.0, 0.0, ir, (0.0, 0.0, 0.0))
        self.controller.reset()
        self.failed = False
        self.trial_start = -1  # stamp (ns) of the current trial's first cycle
        self.done_stamp = -1  # stamp (ns) of the last cycle answered
        self.rb: RangeBearingArray | None = None
        self.goal: GoalBearing | None = None
        self.ir: IrReadings | None = None
        self.odom: Odometry2D | None = None
        self.stamps = [-1, -1, -1, -1]
        self.command = WheelSpeeds()
        self.command.header.frame_id = f"robot_{robot_id}/base_link"

        self.cmd_pub = self.create_publisher(WheelSpeeds, "cmd_wheels", RELIABLE, event_callbacks=QUIET_PUB)
        self.create_subscription(RangeBearingArray, "range_bearing", self._on_range_bearing, qos_profile_sensor_data, event_callbacks=QUIET_SUB)
        self.create_subscription(GoalBearing, "goal_bearing", self._on_goal, qos_profile_sensor_data, event_callbacks=QUIET_SUB)
        self.create_subscription(IrReadings, "ir", self._on_ir, qos_profile_sensor_data, event_callbacks=QUIET_SUB)
        self.create_subscription(Odometry2D, "odom", self._on_odom, qos_profile_sensor_data, event_callbacks=QUIET_SUB)
        self.create_subscription(FailureEvent, "/trial/failures", self._on_failure, RELIABLE, event_callbacks=QUIET_SUB)

    def _on_set_parameters(self, params) -> SetParametersResult:
        values = {}
        for param in params:
            if param.name not in PARAM_BOUNDS:
                continue
            try:
                values[param.name] = validate_value(param.name, param.value)
            except ParameterError as error:
                return SetParametersResult(successful=False, reason=str(error))
        if values:
            current = dict(zip(PARAM_NAMES, self.params.tolist()))
            current.update(values)
            self.params = LDParams.from_mapping(current).as_array()
        return SetParametersResult(successful=True)

    def _on_failure(self, msg: FailureEvent) -> None:
        if msg.robot_id == self.robot_id and _stamp_ns(msg.header.stamp) >= self.trial_start:
            self.failed = True

    def _on_range_bearing(self, msg: RangeBearingArray) -> None:
        self.rb = msg
        self.stamps[0] = _stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[0])

    def _on_goal(self, msg: GoalBearing) -> None:
        self.goal = msg
        self.stamps[1] = _stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[1])

    def _on_ir(self, msg: IrReadings) -> None:
        self.ir = msg
        self.stamps[2] = _stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[2])

    def _on_odom(self, msg: Odometry2D) -> None:
        self.odom = msg
        self.stamps[3] = _stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[3])

    def _try_cycle(self, stamp: int) -> None:
        stamps = self.stamps
        if stamps[0] != stamp or stamps[1] != stamp or stamps[2] != stamp or stamps[3] != stamp:
            return
        command = self.command
        if stamp == self.done_stamp:
            self.cmd_pub.publish(command)  # inputs re-sent: the same answer again
            return
        rb = self.rb
        if rb.cycle == 0:
            self.controller.reset()
            self.failed = False
            self.trial_start = stamp
        if self.failed:
            left = right = 0.0
        else:
            ranges = np.frombuffer(rb.range, dtype=np.float64)
            if len(rb.bearing_x) == len(ranges) and len(rb.bearing_y) == len(ranges):
                bear_x = np.frombuffer(rb.bearing_x, dtype=np.float64)
                bear_y = np.frombuffer(rb.bearing_y, dtype=np.float64)
            else:
                bearing = np.frombuffer(rb.bearing, dtype=np.float64)
                bear_x, bear_y = np.cos(bearing), np.sin(bearing)
            goal = self.goal
            goal_x, goal_y = (goal.x, goal.y) if goal.has_vector else (math.cos(goal.bearing), math.sin(goal.bearing))
            odom = self.odom
            left, right = self.controller.command(self.params, ranges, bear_x, bear_y, goal_x, goal_y,
                                                  np.frombuffer(self.ir.range, dtype=np.float64),
                                                  (odom.x, odom.y, odom.heading))
        command.header.stamp = rb.header.stamp
        command.left = float(left)
        command.right = float(right)
        self.done_stamp = stamp
        self.cmd_pub.publish(command)


def make_executor(kind: str = "single"):
    """One executor for every node of the process: ``single`` (rclpy's) or ``events`` (C++, faster)."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return rclpy.executors.SingleThreadedExecutor()
    raise ValueError(f"unknown executor '{kind}' (known: single, events)")


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog="ld_node", description="LD flocking controller node(s), one per robot")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--robot", type=int, help="run the node of this one robot")
    group.add_argument("--robots", type=int, help="host the nodes of robots FIRST..FIRST+ROBOTS-1 in this process")
    group.add_argument("--ids", help="host the nodes of these robots (comma-separated ids) in this process")
    parser.add_argument("--first", type=int, default=0, help="first robot id hosted with --robots")
    parser.add_argument("--robot-model", default="moorebot")
    parser.add_argument("--executor", default="single", choices=("single", "events"))
    options = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    if options.robot is not None:
        ids = [options.robot]
    elif options.ids:
        try:
            ids = [int(k) for k in options.ids.split(",")]
        except ValueError:
            print(f"ld_node: error: --ids expects comma-separated integers, got '{options.ids}'", file=sys.stderr)
            return 2
    else:
        ids = list(range(options.first, options.first + (options.robots or 1)))
    if any(k < 0 for k in ids):
        print("ld_node: error: robot ids must be non-negative", file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    # No rosout publisher and no type-description service per robot: fewer entities for the executor.
    quiet = [Parameter("start_type_description_service", value=False)]
    nodes = [LDNode(k, options.robot_model, enable_rosout=False, parameter_overrides=quiet) for k in ids]
    return spin_nodes(nodes, make_executor(options.executor))


if __name__ == "__main__":
    sys.exit(main())
