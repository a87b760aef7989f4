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


class FeedOne:
    """Feed an in-process LD node one sensory cycle at a time (its subscription callbacks), as a source would."""

    def __init__(self, node: object, trial: int) -> None:
        self.node = node
        self.trial = trial
        self.t0 = node.get_clock().now().nanoseconds  # type: ignore[attr-defined]

    def announce(self, trial: int, running: bool = True) -> None:
        from flocking_interfaces.msg import TrialState

        self.trial = trial
        self.node.trial._on_state(TrialState(trial=trial, running=running))  # type: ignore[attr-defined]

    def cycle(self, k: int, trial: int | None = None, offset_s: float = 0.0) -> None:
        from flocking_interfaces.msg import GoalBearing, IrReadings, Odometry2D, RangeBearingArray
        from flocking_ros.adapter import to_stamp

        tag = self.trial if trial is None else trial
        stamp = to_stamp(self.t0 + int((0.1 * k + offset_s) * 1e9))
        rb = RangeBearingArray(range=[1.0], bearing=[0.5], cycle=k, trial=tag)
        goal = GoalBearing(bearing=0.3, trial=tag)
        ir = IrReadings(range=[0.8] * 4, trial=tag)
        odom = Odometry2D(x=0.1 * k, y=0.0, heading=0.0, trial=tag)
        for msg in (rb, goal, ir, odom):
            msg.header.stamp = stamp
        node = self.node
        node._on_range_bearing(rb)  # type: ignore[attr-defined]
        for index, msg in enumerate((goal, ir, odom), start=1):
            node._on_companion(index, msg)  # type: ignore[attr-defined]


@pytest.fixture()
def robot(context: object, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[object, FeedOne, list]]:
    from ld_flocking.node import LDNode

    node = LDNode(1, context=context)
    sent: list[tuple[float, float]] = []
    monkeypatch.setattr(node.base.publisher, "publish", lambda msg: sent.append((msg.left, msg.right)))
    try:
        yield node, FeedOne(node, 0), sent
    finally:
        node.destroy_node()


def test_failed_robot_commands_zero_until_the_manager_announces_a_new_trial(robot: tuple) -> None:
    from flocking_interfaces.msg import FailureEvent

    node, feed, sent = robot
    feed.announce(7)
    feed.cycle(0)
    feed.cycle(1)
    assert sent[-1] != (0.0, 0.0)
    node._on_failure(FailureEvent(robot_id=1, cause="injected", trial=7))
    assert sent[-1] == (0.0, 0.0)  # at once, not only at the next cycle
    feed.cycle(2)
    feed.cycle(3)
    assert sent[-2:] == [(0.0, 0.0), (0.0, 0.0)]
    feed.cycle(0, offset_s=1.0)  # a sensing cycle 0 (a replayed bag, a second simulator) does not revive it
    feed.cycle(1, offset_s=1.0)
    assert sent[-1] == (0.0, 0.0) and node.safety.state == "failed"
    feed.announce(8)  # only a new trial does
    feed.cycle(0, offset_s=2.0)
    assert sent[-1] != (0.0, 0.0) and node.safety.state == "running"


def test_failures_and_readings_of_another_trial_are_refused_and_counted(robot: tuple) -> None:
    from flocking_interfaces.msg import FailureEvent

    node, feed, sent = robot
    feed.announce(7)
    feed.cycle(0)
    count = len(sent)
    node._on_failure(FailureEvent(robot_id=1, cause="injected", trial=99))  # another graph's failure
    assert node.safety.state == "running" and len(sent) == count
    feed.cycle(1, trial=99)
    assert len(sent) == count and node.trial.foreign == 4  # all four readings of the cycle refused
    feed.cycle(1)
    assert len(sent) == count + 1 and sent[-1] != (0.0, 0.0)


def test_a_stamp_from_the_future_is_refused_and_cannot_freeze_the_robot(robot: tuple) -> None:
    node, feed, sent = robot
    feed.announce(7)
    feed.cycle(0)
    count = len(sent)
    feed.cycle(1, offset_s=1e5)  # well formed, of this trial, stamped a day ahead
    assert len(sent) == count and node.trial.foreign == 1 and node.refusals.refused == 1
    feed.cycle(1)
    feed.cycle(2)
    assert len(sent) == count + 2 and sent[-1] != (0.0, 0.0)  # real sensing still acted on


def test_a_node_that_joins_a_running_trial_late_is_held_until_the_next(robot: tuple) -> None:
    node, feed, sent = robot
    feed.announce(7)  # the latched announcement a restarted node reads first
    feed.cycle(150)
    feed.cycle(151)
    assert node.safety.state == "held" and sent and all(c == (0.0, 0.0) for c in sent)
    feed.announce(7, running=False)
    feed.announce(8)
    feed.cycle(0, offset_s=20.0)
    assert node.safety.state == "running" and sent[-1] != (0.0, 0.0)


def test_sensing_on_another_clock_is_taken_and_checked_against_itself(robot: tuple) -> None:
    """A robot on the wall clock sensed by a simulator on simulated time (a simulated floor, real robots)."""
    node, feed, sent = robot
    feed.announce(7)
    feed.t0 = 1_000_000_000  # 1 s of simulated time: 1.8e9 s behind this node's wall clock
    feed.cycle(0)
    feed.cycle(1)
    assert len(sent) == 2 and node.trial.foreign == 0
    feed.cycle(2, offset_s=1e5)  # a jump 10^5 s ahead of the stream
    assert len(sent) == 2 and node.trial.foreign == 1
    feed.cycle(2)
    assert len(sent) == 3


def test_a_first_reading_from_the_future_cannot_freeze_a_robot_on_another_clock(robot: tuple) -> None:
    node, feed, sent = robot
    feed.announce(7)
    feed.t0 = 1_000_000_000
    feed.cycle(0, offset_s=1e5)  # the trial's first reading, a day ahead: taken (nothing to compare with)
    feed.cycle(1)  # the real stream, 10^5 s "older": the newest was implausible
    feed.cycle(2)
    assert len(sent) == 3 and sent[-1] != (0.0, 0.0)
