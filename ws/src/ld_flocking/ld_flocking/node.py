"""``ld_node``: the LD controller of one robot as a ROS 2 node (namespace ``/robot_<k>``).

Subscribes (sensor QoS) to ``range_bearing``, ``goal_bearing``, ``ir`` and ``odom``; when all four
inputs of one sensory cycle (same header stamp) have arrived it calls the core controller
(``flocking_core.ld.controller.RobotController``, i.e. ``flocking_core.ld.law.ld_step``) once and publishes
``cmd_wheels``. Bearings are used as the unit vectors the message carries, or as cos/sin of the angles when it
carries angles only.
Told it has failed (``/trial/failures`` naming its robot) it commands zero until the next trial
starts (a ``range_bearing`` message with ``cycle == 0``). A repeated cycle (the simulator re-sent
late inputs) is answered with the same command again, without advancing the controller state.

The 8 LD parameters are ROS parameters (``V``, ``N``, ``C``, ``M``, ``K0``, ``K1``, ``K2``, ``P``) with
descriptions and ranges from ``flocking_core.ld.params``; an out-of-range or non-finite value is refused
with a reason and the old value is kept.

``ld_node --robots 10`` hosts robots 0..9 as ten nodes in one process and one executor (Fast DDS
copes badly with one process per robot); ``ld_node --robot 3`` runs a single robot, as on a real
robot's computer.
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from flocking_core.ld.controller import RobotController
from flocking_core.ld.law import RANGE_BEARING_CONTROLLERS
from flocking_core.ld.params import PARAM_BOUNDS, PARAM_NAMES, LDParams, ParameterError, validate_value
from flocking_core.ld.robot import load_robot
from flocking_interfaces.msg import FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray, WheelSpeeds
from flocking_ros.adapter import QUIET_PUB, QUIET_SUB, RELIABLE, SENSOR, ld_descriptor, ld_ros_value, stamp_ns, text
from flocking_ros.spin import EXECUTORS, make_executor, spin_nodes


class LDNode(Node):
    """One robot's LD controller; see the module docstring."""

    def __init__(self, robot_id: int, robot_model: str = "moorebot", **kwargs: Any) -> None:
        super().__init__("ld_node", namespace=f"/robot_{robot_id}", **kwargs)
        self.robot_id = robot_id
        self.declare_parameter("robot_id", robot_id, ParameterDescriptor(
            description="index of this robot in the swarm (namespace /robot_<robot_id>)", read_only=True))
        self.declare_parameter("robot_model", robot_model, text(
            "robot model name or YAML path (IR layout, wheel limits)", read_only=True))
        self.declare_parameter("controller", "ld", text(
            "control law: ld, or centring (LD without the dCoM term)", read_only=True))
        defaults = LDParams.default()
        for name in PARAM_NAMES:
            self.declare_parameter(name, ld_ros_value(name, getattr(defaults, name)), ld_descriptor(name))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.params = LDParams.from_mapping({name: self.get_parameter(name).value for name in PARAM_NAMES}).as_array()

        controller = self.get_parameter("controller").value
        if controller not in RANGE_BEARING_CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(RANGE_BEARING_CONTROLLERS)} (the laws that run "
                             f"from range and bearing alone), got '{controller}'")
        model = load_robot(self.get_parameter("robot_model").value)
        self.controller = RobotController(model, controller)
        # Warm up (numba dispatch, first-call costs) so that the first cycle of a trial is not late.
        ir = np.full(len(model.ir_angles), model.ir_max_range)
        self.controller.command(self.params, np.ones(1), np.ones(1), np.zeros(1), 1.0, 0.0, ir, (0.0, 0.0, 0.0))
        self.controller.reset()
        self.failed = False
        self.trial_start = -1  # stamp (ns) of the current trial's first cycle
        self.done_stamp = -1  # stamp (ns) of the last cycle answered
        self.rb = RangeBearingArray()  # the latest inputs; read only once all four share a stamp
        self.goal = GoalBearing()
        self.ir = IrReadings()
        self.odom = Odometry2D()
        self.stamps = [-1, -1, -1, -1]
        self.command = WheelSpeeds()
        self.command.header.frame_id = f"robot_{robot_id}/base_link"

        self.cmd_pub = self.create_publisher(WheelSpeeds, "cmd_wheels", RELIABLE, event_callbacks=QUIET_PUB)
        self.create_subscription(RangeBearingArray, "range_bearing", self._on_range_bearing, SENSOR,
                                 event_callbacks=QUIET_SUB)
        self.create_subscription(GoalBearing, "goal_bearing", self._on_goal, SENSOR, event_callbacks=QUIET_SUB)
        self.create_subscription(IrReadings, "ir", self._on_ir, SENSOR, event_callbacks=QUIET_SUB)
        self.create_subscription(Odometry2D, "odom", self._on_odom, SENSOR, event_callbacks=QUIET_SUB)
        self.create_subscription(FailureEvent, "/trial/failures", self._on_failure, RELIABLE, event_callbacks=QUIET_SUB)

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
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
        if msg.robot_id == self.robot_id and stamp_ns(msg.header.stamp) >= self.trial_start:
            self.failed = True

    def _on_range_bearing(self, msg: RangeBearingArray) -> None:
        self.rb = msg
        self.stamps[0] = stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[0])

    def _on_goal(self, msg: GoalBearing) -> None:
        self.goal = msg
        self.stamps[1] = stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[1])

    def _on_ir(self, msg: IrReadings) -> None:
        self.ir = msg
        self.stamps[2] = stamp_ns(msg.header.stamp)
        self._try_cycle(self.stamps[2])

    def _on_odom(self, msg: Odometry2D) -> None:
        self.odom = msg
        self.stamps[3] = stamp_ns(msg.header.stamp)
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


def main(args: list[str] | None = None) -> int:
    """Run the LD node(s) of the robots named on the command line; exit status 2 on a bad argument."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog="ld_node", description="LD flocking controller node(s), one per robot")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--robot", type=int, help="run the node of this one robot")
    group.add_argument("--robots", type=int, help="host the nodes of robots FIRST..FIRST+ROBOTS-1 in this process")
    group.add_argument("--ids", help="host the nodes of these robots (comma-separated ids) in this process")
    parser.add_argument("--first", type=int, default=0, help="first robot id hosted with --robots")
    parser.add_argument("--robot-model", default="moorebot")
    parser.add_argument("--executor", default="single", choices=EXECUTORS)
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
    nodes: list[LDNode] = []
    try:
        for k in ids:
            nodes.append(LDNode(k, options.robot_model, enable_rosout=False, parameter_overrides=quiet))
    except ValueError as error:  # a bad controller or robot model (ModelError is a ValueError)
        print(f"ld_node: error: {error}", file=sys.stderr)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    return spin_nodes(nodes, make_executor(options.executor))


if __name__ == "__main__":
    sys.exit(main())
