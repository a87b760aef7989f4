"""The LD node in-process (no graph).

Parameter declarations, run-time LD parameter changes and their refusals, the controllers it
accepts, and its failure behaviour. Own rclpy context, isolated ROS environment (``ros_env_factory``).
"""
from __future__ import annotations

import math
from typing import Callable, ContextManager, Iterator

import pytest


@pytest.fixture()
def context(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[object]:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(83):
        ctx = Context()
        rclpy.init(context=ctx)
        yield ctx
        rclpy.try_shutdown(context=ctx)


def test_ld_parameters_declared_with_descriptions_and_ranges(context: object) -> None:
    from flocking_core.ld.params import PARAM_BOUNDS, PARAM_NAMES
    from ld_flocking.node import LDNode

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
        assert node.describe_parameter("controller").read_only
    finally:
        node.destroy_node()


def test_ld_parameter_changes_and_refusals(context: object) -> None:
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


def test_controllers_from_range_and_bearing_only(context: object) -> None:
    from rclpy.parameter import Parameter

    from flocking_core.ld.law import RANGE_BEARING_CONTROLLERS
    from ld_flocking.node import LDNode

    for controller in RANGE_BEARING_CONTROLLERS:
        LDNode(0, context=context, parameter_overrides=[Parameter("controller", value=controller)]).destroy_node()
    with pytest.raises(ValueError, match="controller must be one of ld, centring .*got 'boids'"):
        LDNode(0, context=context, parameter_overrides=[Parameter("controller", value="boids")])


def test_main_refuses_boids_with_exit_status_2(ros_env_factory: Callable[[int], ContextManager[None]],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from ld_flocking.node import main

    with ros_env_factory(84):
        status = main(["ld_node", "--robot", "0", "--ros-args", "-p", "controller:=boids"])
    assert status == 2
    assert "ld_node: error: controller must be one of ld, centring" in capsys.readouterr().err


def test_failed_robot_commands_zero_until_next_trial(context: object, monkeypatch: pytest.MonkeyPatch) -> None:
    from builtin_interfaces.msg import Time

    from flocking_interfaces.msg import FailureEvent, GoalBearing, IrReadings, Odometry2D, RangeBearingArray
    from ld_flocking.node import LDNode

    node = LDNode(1, context=context)
    sent: list[tuple[float, float]] = []
    monkeypatch.setattr(node.base.publisher, "publish", lambda msg: sent.append((msg.left, msg.right)))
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
        assert sent[-1] == (0.0, 0.0)  # at once, not only at the next cycle
        cycle(2)
        cycle(3)
        assert sent[-2:] == [(0.0, 0.0), (0.0, 0.0)]
        cycle(0)  # a new trial: working again
        assert sent[-1] != (0.0, 0.0)
    finally:
        node.destroy_node()
