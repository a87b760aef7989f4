"""Repositioning by driving through the graph, in real time with the tracker in the loop.

A real-time graph with ``sensing`` = ``tracker`` and ``reposition`` = ``drive``: the simulated floor
steps continuously, the camera renders it at 10 Hz of simulated time, the tracker tracks the robots,
and before each trial the trial manager drives every robot from where it is to the start poses of
the trial's seed on the tracked poses, then runs the trial. Checked: the drive report (every robot
within 5 cm and 10 deg, mode drive) and that the trial ran from there, twice in a row (the second
drive starts where the first trial ended); and that robots that cannot get there in time make the
trial fail before it starts, naming them, after which the next trial runs. Every wait is bounded;
DDS stays on this host (ros_env_factory, offset 32).
"""
from __future__ import annotations

import math
from typing import Any, Iterator

import pytest

ROBOTS = 4
WORLD = "obs1"
TIME_SCALE = 2.0  # simulated s per wall s


def _set_manager_parameter(name: str, value: float) -> None:
    """Set one of the trial manager's ROS parameters (its SetParameters service), bounded."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("lab_drive_test_params", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(SetParameters, "/trial_manager/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        value_msg = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=value_msg)]))
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().results[0].successful
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture(scope="module")
def driving_lab(ros_env_factory: Any) -> Iterator[Any]:
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    config = GraphConfig(world=WORLD, robots=ROBOTS, mode="realtime", sensing="tracker", reposition="drive",
                         watchdog_timeout=0.5, extra_sim={"time_scale": TIME_SCALE})
    with ros_env_factory(32), Graph(config), TrialClient(timeout=30.0, lost_after=10.0) as client:
        client.wait_ready(ROBOTS, timeout=300.0)  # a cold numba cache: every node compiles before it is ready
        yield client


def test_robots_are_driven_to_each_trial_start(driving_lab: Any) -> None:
    for seed in (1, 2):
        outcome = driving_lab.run_trial(world=WORLD, theta=0.0, seed=seed, timeout=8.0, wall_timeout=300.0)
        drive = outcome.reposition
        assert drive is not None and drive["mode"] == "drive" and drive["success"], drive
        assert drive["max_position_error_m"] <= 0.05 and drive["max_heading_error_deg"] <= 10.0
        assert 0.0 < drive["elapsed_s"] <= 90.0
        assert outcome.pose_source == "overhead_tracker" and math.isfinite(outcome.C)
        assert outcome.T == pytest.approx(8.0, abs=0.2)


def test_robots_that_cannot_get_there_in_time_stop_the_trial_before_it_starts(driving_lab: Any) -> None:
    from trial_manager.client import TrialRejected

    _set_manager_parameter("reposition_timeout", 1.0)
    try:
        with pytest.raises(TrialRejected, match=r"repositioning failed: .*robot \d"):
            driving_lab.run_trial(world=WORLD, theta=0.0, seed=3, timeout=5.0, wall_timeout=120.0)
    finally:
        _set_manager_parameter("reposition_timeout", 90.0)
    outcome = driving_lab.run_trial(world=WORLD, theta=0.0, seed=4, timeout=3.0, wall_timeout=300.0)
    assert outcome.reposition is not None and outcome.reposition["success"]
