"""The simulator's actuator limits, twist bases, time scale and sensing QoS, with real ROS traffic.

A realtime simulator node (tiny5 world, no LD nodes) and a test node in one rclpy context: the test
node repositions the robots, starts the trial with ``/sim/go``, publishes bad and good commands on
``/robot_<k>/cmd_wheels`` (or ``cmd_vel``) and reads ``/sim/cycle``. Every wait has a deadline.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator

import pytest

WORLD = str(Path(__file__).resolve().parents[4] / "tests" / "fixtures" / "tiny5.yaml")


@pytest.fixture()
def context(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[object]:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(6):
        ctx = Context()
        rclpy.init(context=ctx)
        yield ctx
        rclpy.try_shutdown(context=ctx)


class Bench:
    """A simulator node and a test node (publishers of commands, subscriber of ticks) on one executor."""

    def __init__(self, context: Any, **params: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from flocking_interfaces.msg import SimCycle
        from flocking_ros.adapter import RELIABLE
        from swarm_sim.sim_node import SimNode

        overrides = [Parameter(name, value=value) for name, value in
                     dict(dict(world=WORLD, mode="realtime", watchdog_timeout=30.0), **params).items()]
        self.sim = SimNode(context=context, parameter_overrides=overrides)
        self.node = Node("sim_commands_test", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.node)
        self.ticks: list[Any] = []
        self.node.create_subscription(SimCycle, "/sim/cycle", self.ticks.append, RELIABLE)
        self.pubs: dict[str, Any] = {}

    def spin_until(self, done: Callable[[], Any], timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < deadline, "timed out"
            self.executor.spin_once(timeout_sec=0.02)

    def start_trial(self) -> None:
        """Wait for the test node's publishers to match, reposition and send the first /sim/go."""
        from flocking_interfaces.msg import CycleGo
        from flocking_interfaces.srv import Reposition

        self.spin_until(lambda: all(p.get_subscription_count() for p in self.pubs.values()))
        answer = self.sim._on_reposition(Reposition.Request(seed=2), Reposition.Response())
        assert answer.success, answer.message
        go = CycleGo(cycle=0)
        go.header.stamp = answer.poses.header.stamp
        self.sim._on_go(go)

    def publisher(self, msg_type: Any, topic: str) -> Any:
        from flocking_ros.adapter import RELIABLE

        self.pubs[topic] = self.node.create_publisher(msg_type, topic, RELIABLE)
        return self.pubs[topic]

    def close(self) -> None:
        self.executor.shutdown()
        self.sim.destroy_node()
        self.node.destroy_node()


def _wheels(left: float, right: float) -> Any:
    from flocking_interfaces.msg import WheelSpeeds

    return WheelSpeeds(left=left, right=right)


def test_bad_wheel_commands_are_clipped_or_ignored_and_counted(context: object) -> None:
    from flocking_interfaces.msg import WheelSpeeds

    bench = Bench(context, robots=3)
    try:
        limit = bench.sim.robot.max_wheel_speed
        pubs = [bench.publisher(WheelSpeeds, f"/robot_{k}/cmd_wheels") for k in range(3)]
        bench.start_trial()
        pubs[0].publish(_wheels(0.1, 0.1))
        bench.spin_until(lambda: bench.ticks and bench.ticks[-1].left[0] == 0.1)
        pubs[0].publish(_wheels(math.nan, 0.1))  # ignored: robot 0 keeps (0.1, 0.1)
        pubs[1].publish(_wheels(math.inf, -math.inf))  # ignored: robot 1 keeps zero
        pubs[2].publish(_wheels(1e6, -1e6))  # clipped to the model's limit
        bench.spin_until(lambda: list(bench.ticks[-1].rejected_commands) == [1, 1, 0]
                         and list(bench.ticks[-1].clamped_commands) == [0, 0, 1])
        bench.spin_until(lambda: bench.ticks[-1].left[2] == limit)
        count = len(bench.ticks)
        bench.spin_until(lambda: len(bench.ticks) >= count + 3)  # a few more cycles with the same commands
        last = bench.ticks[-1]
        assert list(last.left) == [0.1, 0.0, limit] and list(last.right) == [0.1, 0.0, -limit]
        assert list(last.rejected_commands) == [1, 1, 0] and list(last.clamped_commands) == [0, 0, 1]
        assert all(math.isfinite(v) for tick in bench.ticks for v in (*tick.x, *tick.y, *tick.heading))
        assert all(abs(v) <= limit for tick in bench.ticks for v in (*tick.left, *tick.right))
        bench.start_trial()  # a new trial counts afresh
        bench.spin_until(lambda: bench.ticks[-1].cycle == 1 and list(bench.ticks[-1].rejected_commands) == [0] * 3)
    finally:
        bench.close()


def test_twist_base_takes_cmd_vel(context: object) -> None:
    from geometry_msgs.msg import Twist

    bench = Bench(context, robots=2, robot_model="moorebot_twist")
    try:
        pubs = [bench.publisher(Twist, f"/robot_{k}/cmd_vel") for k in range(2)]
        bench.start_trial()
        assert bench.node.count_subscribers("/robot_0/cmd_wheels") == 0
        forward = Twist()
        forward.linear.x = 0.2
        spin = Twist()
        spin.angular.z = 100.0  # far beyond the wheels' limit: clipped
        pubs[0].publish(forward)
        pubs[1].publish(spin)
        bench.spin_until(lambda: bench.ticks and list(bench.ticks[-1].clamped_commands) == [0, 1]
                         and bench.ticks[-1].left[0] > 0.0)
        start = len(bench.ticks)
        bench.spin_until(lambda: len(bench.ticks) >= start + 5)
        ticks = bench.ticks[start:]
        limit = bench.sim.robot.max_wheel_speed
        assert all((t.left[0], t.right[0], t.left[1], t.right[1]) == pytest.approx((0.2, 0.2, -limit, limit))
                   for t in ticks)
        moved = math.hypot(ticks[-1].x[0] - ticks[0].x[0], ticks[-1].y[0] - ticks[0].y[0])
        assert moved == pytest.approx(0.2 * 0.1 * (len(ticks) - 1), rel=0.2)
        nan = Twist()
        nan.linear.x = math.nan
        pubs[0].publish(nan)
        bench.spin_until(lambda: list(bench.ticks[-1].rejected_commands) == [1, 0])
        assert bench.ticks[-1].left[0] == pytest.approx(0.2)
    finally:
        bench.close()


def test_time_scale_and_offered_sensing_deadline(context: object) -> None:
    bench = Bench(context, robots=2, time_scale=5.0, sensing_deadline=0.2)
    try:
        for name in ("time_scale", "sensing_deadline"):
            descriptor = bench.sim.describe_parameter(name)
            assert descriptor.description and descriptor.floating_point_range, name
        scale = bench.sim.describe_parameter("time_scale").floating_point_range[0]
        assert (scale.from_value, scale.to_value) == (0.1, 20.0)
        infos = bench.node.get_publishers_info_by_topic("/robot_1/range_bearing")
        assert len(infos) == 1
        qos = infos[0].qos_profile
        assert qos.deadline.nanoseconds == 200_000_000 and qos.reliability.name == "BEST_EFFORT"
        # 5 simulated s per wall s: the stepping timer runs every dt / 5 = 20 ms of wall time, and cycles come
        # no faster than that (a busy machine may make them slower: that is no fault of the simulator's)
        assert 20_000_000 in [timer.timer_period_ns for timer in bench.sim.timers]
        bench.start_trial()
        bench.spin_until(lambda: len(bench.ticks) >= 1, timeout=60.0)
        first, started = len(bench.ticks), time.monotonic()
        bench.spin_until(lambda: len(bench.ticks) >= first + 25, timeout=60.0)
        rate = (len(bench.ticks) - first) / (time.monotonic() - started)
        assert rate <= 55.0, rate
    finally:
        bench.close()
