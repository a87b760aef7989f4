"""The nodes in-process (no graph): parameter declarations, run-time LD parameter changes and their
refusals, and the LD node's failure behaviour. Own rclpy context, LOCALHOST discovery, a
ROS_DOMAIN_ID derived from this process's id.
"""
from __future__ import annotations

import math
import os

import pytest


@pytest.fixture()
def context(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(1 + (os.getpid() + 83) % 100))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_ld_parameters_declared_with_descriptions_and_ranges(context):
    from ld_flocking.node import LDNode
    from ld_flocking.params import PARAM_BOUNDS, PARAM_NAMES

    node = LDNode(2, context=context)
    try:
        assert node.get_namespace() == "/robot_2"
        for name in PARAM_NAMES:
            descriptor = node.describe_parameter(name)
            assert descriptor.description
            ranges = descriptor.integer_range if name == "N" else descriptor.floating_point_range
            assert len(ranges) == 1
            assert (ranges[0].from_value, ranges[0].to_value) == pytest.approx(PARAM_BOUNDS[name])
        assert node.describe_parameter("robot_id").read_only
    finally:
        node.destroy_node()


def test_ld_parameter_changes_and_refusals(context):
    from rclpy.parameter import Parameter

    from ld_flocking.node import LDNode

    node = LDNode(0, context=context)
    try:
        assert node.set_parameters([Parameter("V", value=0.25)])[0].successful
        assert node.params[0] == 0.25
        for name, value in (("V", math.nan), ("V", 5.0), ("C", -1.0), ("K0", math.inf), ("N", 12)):
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and result.reason, (name, value)
        assert node.get_parameter("V").value == 0.25 and node.params[0] == 0.25
        assert not node.set_parameters([Parameter("N", value=2.5)])[0].successful  # N is an integer count
        assert node.set_parameters([Parameter("N", value=6)])[0].successful and node.params[1] == 6.0
    finally:
        node.destroy_node()


def test_failed_robot_commands_zero_until_next_trial(context):
    from builtin_interfaces.msg import Time

    from flocking_interfaces.msg import FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray
    from ld_flocking.node import LDNode

    node = LDNode(1, context=context)
    sent = []
    node.cmd_pub.publish = lambda msg: sent.append((msg.left, msg.right))
    try:
        def cycle(k: int) -> None:
            stamp = Time(sec=10 + k)
            rb = RangeBearingArray(range=[1.0], bearing=[0.5], cycle=k)
            rb.header.stamp = stamp
            goal = GoalBearing(bearing=0.3)
            goal.header.stamp = stamp
            ir = IrReadings(range=[0.8] * 4)
            ir.header.stamp = stamp
            odom = Odometry2D(x=0.1 * k, y=0.0, heading=0.0)
            odom.header.stamp = stamp
            node._on_range_bearing(rb)
            node._on_goal(goal)
            node._on_ir(ir)
            node._on_odom(odom)

        cycle(0)
        cycle(1)
        assert sent[-1] != (0.0, 0.0)
        event = FailureEvent(robot_id=1, cause="injected")
        event.header.stamp = Time(sec=11)
        node._on_failure(event)
        cycle(2)
        cycle(3)
        assert sent[-2:] == [(0.0, 0.0), (0.0, 0.0)]
        cycle(0)  # a new trial: working again
        assert sent[-1] != (0.0, 0.0)
    finally:
        node.destroy_node()


def test_simulator_parameters_declared(context):
    from swarm_sim.sim_node import SimNode

    node = SimNode(context=context)
    try:
        for name in ("robots", "dt", "watchdog_timeout", "resend_after", "clock_period", "range_noise", "bearing_noise"):
            descriptor = node.describe_parameter(name)
            assert descriptor.description
            assert descriptor.floating_point_range or descriptor.integer_range, name
        for name in ("world", "backend", "mode", "robot_model"):
            assert node.describe_parameter(name).description
    finally:
        node.destroy_node()
