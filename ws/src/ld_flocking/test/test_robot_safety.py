"""The LD node's robot-side safety, driven over DDS by a real publisher node.

In-process: several LD nodes (one per behaviour, each its own robot id and parameters) and a driver
node in one context, spun by an executor in a thread; the driver publishes sensing, failure events
and listens to the commands and the RobotStatus. As processes: ``ld_node`` and ``flock robot`` stopped
by SIGTERM, SIGINT and SIGHUP command zero before they exit with status 0.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator

import pytest

T0 = time.time_ns()  # ns: stamp of cycle 0 (wall clock: the LD nodes refuse stamps far from theirs)
DT = 100_000_000  # ns between cycles (stamp time)
IR_CLEAR = [0.8] * 4


def stamp_of(cycle: int, offset: int = 0) -> int:
    """Stamp (ns) of sensing cycle ``cycle``."""
    return T0 + offset + cycle * DT


def wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``predicate`` until it returns something truthy (returned) or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.005)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Driver:
    """A node that feeds robots their sensing and records what they command and report."""

    def __init__(self, context: Any, robots: list[int], twist: tuple[int, ...] = (), name: str = "driver") -> None:
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.duration import Duration
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from flocking_interfaces.msg import (
            FailureEvent,
            GoalBearing,
            IrReadings,
            Odometry2D,
            RangeBearingArray,
            RobotStatus,
            WheelSpeeds,
        )

        self.node = rclpy.create_node(name, context=context)
        offered = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.1))
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs: dict[tuple[int, str], Any] = {}
        self.commands: dict[int, list[tuple[float, int, float, float]]] = {k: [] for k in robots}  # (t, stamp, l, r)
        self.twists: dict[int, list[Any]] = {k: [] for k in twist}
        self.status: dict[int, list[Any]] = {k: [] for k in robots}
        self.lock = threading.Lock()
        for k in robots:
            for topic, kind in (("range_bearing", RangeBearingArray), ("goal_bearing", GoalBearing),
                                ("ir", IrReadings), ("odom", Odometry2D)):
                self.pubs[(k, topic)] = self.node.create_publisher(kind, f"/robot_{k}/{topic}", offered)
            self.node.create_subscription(WheelSpeeds, f"/robot_{k}/cmd_wheels", self._recorder(self.commands[k]),
                                          reliable)
            self.node.create_subscription(RobotStatus, f"/robot_{k}/status", self._recorder(self.status[k], raw=True),
                                          reliable)
        for k in twist:
            self.node.create_subscription(Twist, f"/robot_{k}/cmd_vel", self._recorder(self.twists[k], raw=True),
                                          reliable)
        self.failures = self.node.create_publisher(FailureEvent, "/trial/failures", reliable)
        from flocking_interfaces.msg import TrialState
        from flocking_ros.trial_tag import TRIAL_CURRENT, TRIAL_QOS

        self.trial_pub = self.node.create_publisher(TrialState, TRIAL_CURRENT, TRIAL_QOS)
        self.trial = 0  # the trial announced (0: none, as without a trial manager)

    def announce(self, trial: int) -> None:
        """Announce a new running trial, as the trial manager does; readings and failures are tagged with it."""
        from flocking_interfaces.msg import TrialState

        self.trial = trial
        self.trial_pub.publish(TrialState(trial=trial, running=True))

    def _recorder(self, out: list[Any], raw: bool = False) -> Callable[[Any], None]:
        from flocking_ros.adapter import stamp_ns

        def record(msg: Any) -> None:
            with self.lock:
                out.append(msg if raw else (time.monotonic(), stamp_ns(msg.header.stamp), msg.left, msg.right))
        return record

    def matched(self, k: int) -> bool:
        """Whether robot ``k``'s node subscribes to every sensing topic."""
        return all(self.pubs[(k, t)].get_subscription_count() > 0 for t in ("range_bearing", "goal_bearing", "ir",
                                                                            "odom"))

    def publish(self, k: int, cycle: int, stamp: int, skip: tuple[str, ...] = (), **bad: Any) -> None:
        """Publish robot ``k``'s inputs of one cycle (all but ``skip``); ``bad`` overrides message fields."""
        from flocking_interfaces.msg import GoalBearing, IrReadings, Odometry2D, RangeBearingArray
        from flocking_ros.adapter import to_stamp

        msgs = {"odom": Odometry2D(x=0.01 * cycle, y=0.0, heading=0.02 * cycle),
                "ir": IrReadings(range=IR_CLEAR, angle=[1.0, 0.3, -0.3, -1.0], min_range=0.1, max_range=0.8),
                "goal_bearing": GoalBearing(bearing=0.3),
                "range_bearing": RangeBearingArray(range=[1.0, 1.5], bearing=[0.5, -0.4], cycle=cycle)}
        for msg in msgs.values():
            msg.trial = self.trial
        for key, value in bad.items():
            topic, field = key.split("__")
            setattr(msgs[topic], field, value)
        for topic, msg in msgs.items():
            if topic not in skip:
                msg.header.stamp = to_stamp(stamp)
                self.pubs[(k, topic)].publish(msg)

    def fail(self, k: int, stamp: int) -> None:
        """Tell robot ``k`` it has failed."""
        from flocking_interfaces.msg import FailureEvent
        from flocking_ros.adapter import to_stamp

        event = FailureEvent(robot_id=k, cause="injected", trial=self.trial)
        event.header.stamp = to_stamp(stamp)
        self.failures.publish(event)

    def command_for(self, k: int, stamp: int) -> tuple[float, int, float, float] | None:
        """Return the first command of robot ``k`` stamped ``stamp``, if any came."""
        with self.lock:
            return next((c for c in self.commands[k] if c[1] == stamp), None)

    def last_status(self, k: int) -> Any:
        """Robot ``k``'s latest RobotStatus (None before the first)."""
        with self.lock:
            return self.status[k][-1] if self.status[k] else None

    def state_is(self, k: int, state: str) -> Any:
        """Robot ``k``'s latest status if its state is ``state``."""
        status = self.last_status(k)
        return status if status is not None and status.state == state else None


class Spinner:
    """Spin nodes on a single-threaded executor in a thread."""

    def __init__(self, context: Any, nodes: list[Any]) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        """Stop spinning and join the thread."""
        self.running = False
        self.thread.join(timeout=5.0)


STALE, FAIL, REFUSE, WHEELS, TWIST, COMPANION = range(6)  # robot ids, one per behaviour
LONG_AGE: list[tuple[str, Any]] = [("max_sensing_age", 5.0)]


@pytest.fixture(scope="module")
def rig(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Driver]:
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ld_flocking.node import LDNode

    settings: dict[int, list[tuple[str, Any]]] = {
        STALE: [("max_sensing_age", 0.3)], FAIL: LONG_AGE, REFUSE: LONG_AGE, WHEELS: LONG_AGE,
        TWIST: LONG_AGE + [("base", "twist")], COMPANION: [("max_sensing_age", 0.3), ("companion_wait", 0.05)]}
    with ros_env_factory(1):
        context = Context()
        rclpy.init(context=context)
        nodes = [LDNode(k, context=context, parameter_overrides=[Parameter(name, value=value) for name, value in
                                                                  pairs + [("status_period", 0.1),
                                                                           ("max_stamp_skew", 1e6)]])
                 for k, pairs in settings.items()]
        driver = Driver(context, list(settings), twist=(TWIST,))
        spinner = Spinner(context, nodes + [driver.node])
        try:
            wait_for(lambda: all(driver.matched(k) and driver.last_status(k) for k in settings), 15.0,
                     "the LD nodes to match")
            yield driver
        finally:
            spinner.stop()
            for node in nodes + [driver.node]:
                node.destroy_node()
            rclpy.try_shutdown(context=context)


def run_cycles(rig: Driver, k: int, cycles: range, offset: int = 0, **kw: Any) -> tuple[float, int, float, float]:
    """Publish cycles (one at a time, each answered); return the last answer."""
    answer = None
    for c in cycles:
        for _ in range(10):  # re-sent (same stamp, answered alike) should a best-effort message be lost
            rig.publish(k, c, stamp_of(c, offset), **kw)
            try:
                answer = wait_for(lambda: rig.command_for(k, stamp_of(c, offset)), 0.5, "")
                break
            except AssertionError:
                continue
        assert answer is not None and answer[1] == stamp_of(c, offset), f"robot {k} did not answer cycle {c}"
    assert answer is not None
    return answer


def test_stale_sensing_stops_the_base_and_fresh_sensing_resumes(rig: Driver) -> None:
    answer = run_cycles(rig, STALE, range(6))
    assert (answer[2], answer[3]) != (0.0, 0.0)
    silent_since = time.monotonic()
    status = wait_for(lambda: rig.state_is(STALE, "stale"), 2.0, "state stale")
    with rig.lock:
        last = rig.commands[STALE][-1]
    assert (last[2], last[3]) == (0.0, 0.0) and last[1] == stamp_of(5)  # zero, stamped with the last cycle answered
    assert last[0] - silent_since <= 0.3 + 0.2
    assert status.stale_stops == 1
    answer = run_cycles(rig, STALE, range(6, 9))
    assert (answer[2], answer[3]) != (0.0, 0.0)
    wait_for(lambda: rig.state_is(STALE, "running"), 2.0, "state running again")


def test_failed_robot_stops_at_once_until_the_next_trial(rig: Driver) -> None:
    run_cycles(rig, FAIL, range(4))
    told = time.monotonic()
    rig.fail(FAIL, stamp_of(3))
    wait_for(lambda: rig.state_is(FAIL, "failed"), 2.0, "state failed")
    with rig.lock:
        zero = [c for c in rig.commands[FAIL] if c[0] >= told]
    assert zero and (zero[0][2], zero[0][3]) == (0.0, 0.0)  # without waiting for the next cycle
    answer = run_cycles(rig, FAIL, range(4, 6))
    assert (answer[2], answer[3]) == (0.0, 0.0)
    answer = run_cycles(rig, FAIL, range(1), offset=10 * DT)  # a sensing cycle 0 alone does not revive it
    assert (answer[2], answer[3]) == (0.0, 0.0) and rig.state_is(FAIL, "failed")
    rig.announce(11)  # the trial manager's new trial does
    wait_for(lambda: (s := rig.last_status(FAIL)) is not None and s.trial == 11, 5.0, "the new trial to arrive")
    answer = run_cycles(rig, FAIL, range(1), offset=20 * DT)
    assert (answer[2], answer[3]) != (0.0, 0.0)
    wait_for(lambda: rig.state_is(FAIL, "running"), 2.0, "state running in the new trial")


BAD_INPUTS: list[dict[str, Any]] = [
    {"range_bearing__range": [math.nan, 1.0]},
    {"range_bearing__range": [-1.0, 1.0]},
    {"range_bearing__bearing": [math.inf, 0.1]},
    {"range_bearing__bearing": [0.1]},
    {"range_bearing__bearing_x": [1.0, 0.0], "range_bearing__bearing_y": [0.0]},
    {"goal_bearing__bearing": math.nan},
    {"goal_bearing__has_vector": True, "goal_bearing__x": math.inf},
    {"ir__range": [0.5, math.nan, 0.5, 0.5]},
    {"ir__range": [0.5, -0.1, 0.5, 0.5]},
    {"ir__range": [0.5, 0.5, 0.5]},
    {"odom__heading": math.inf},
    {"odom__x": math.nan},
]


def test_non_finite_negative_and_inconsistent_inputs_are_refused_and_counted(rig: Driver) -> None:
    run_cycles(rig, REFUSE, range(2))
    base = wait_for(lambda: rig.last_status(REFUSE), 2.0, "a status")
    assert base.inputs_refused == 0
    for n, bad in enumerate(BAD_INPUTS, start=1):
        topic = next(iter(bad)).split("__")[0]
        skip = tuple(t for t in ("range_bearing", "goal_bearing", "ir", "odom") if t != topic)
        rig.publish(REFUSE, 2 + n, stamp_of(2 + n), skip=skip, **bad)
        wait_for(lambda: (s := rig.last_status(REFUSE)) is not None and s.inputs_refused >= n, 3.0,
                 f"refusal {n} counted ({bad})")
    assert rig.last_status(REFUSE).inputs_refused == len(BAD_INPUTS)
    for n, bad in enumerate(BAD_INPUTS, start=1):  # with valid companions: still not acted on
        rig.publish(REFUSE, 20 + n, stamp_of(20 + n), **bad)
    answer = run_cycles(rig, REFUSE, range(40, 42))  # the node keeps running
    assert (answer[2], answer[3]) != (0.0, 0.0)
    assert all(rig.command_for(REFUSE, stamp_of(20 + n)) is None for n in range(1, len(BAD_INPUTS) + 1))
    assert rig.state_is(REFUSE, "running")


def test_twist_base_publishes_the_converted_wheel_command(rig: Driver) -> None:
    from flocking_core.ld.actuation import wheels_to_twist
    from flocking_core.ld.robot import load_robot

    wheels = run_cycles(rig, WHEELS, range(5))
    for c in range(5):
        rig.publish(TWIST, c, stamp_of(c))
        wait_for(lambda: len(rig.twists[TWIST]) > c, 5.0, f"the twist of cycle {c}")
    assert wheels[2] != wheels[3]  # turning: both fields are exercised
    twist = rig.twists[TWIST][-1]
    linear, angular = wheels_to_twist(wheels[2], wheels[3], load_robot("moorebot").wheel_base)
    assert twist.linear.y == 0.0 and twist.linear.z == 0.0
    assert (twist.linear.x, twist.angular.z) == (float(linear), float(angular))
    assert rig.commands[TWIST] == []  # nothing on cmd_wheels


def test_companion_wait_acts_on_the_freshest_inputs(rig: Driver) -> None:
    run_cycles(rig, COMPANION, range(1))
    rig.publish(COMPANION, 1, stamp_of(1), skip=("ir",))  # IR lost: act with cycle 0's, 0.1 s older
    answer = wait_for(lambda: rig.command_for(COMPANION, stamp_of(1)), 2.0, "the answer without IR")
    assert (answer[2], answer[3]) != (0.0, 0.0)
    run_cycles(rig, COMPANION, range(3, 4))  # cycle 2 lost
    status = wait_for(lambda: (s := rig.last_status(COMPANION)) and s.cycles_received == 3 and s, 2.0, "the counts")
    assert status.cycles_missed == 1
    rig.publish(COMPANION, 10, stamp_of(10), skip=("ir", "goal_bearing", "odom"))  # companions 0.7 s older
    answer = wait_for(lambda: rig.command_for(COMPANION, stamp_of(10)), 2.0, "the answer without fresh companions")
    assert (answer[2], answer[3]) == (0.0, 0.0)
    rig.publish(COMPANION, 9, stamp_of(9))  # older than one received: never acted on
    answer = run_cycles(rig, COMPANION, range(11, 12))
    assert rig.command_for(COMPANION, stamp_of(9)) is None
    assert (answer[2], answer[3]) != (0.0, 0.0)


# ---------------------------------------------------------------------------- processes and signals
ROOT = Path(__file__).resolve().parents[4]
CONFIG = "max_sensing_age: 5.0\ncompanion_wait: 0.0\nld: {V: 0.25}\n"


def resend(driver: Driver, k: int, stamp: int) -> tuple[float, int, float, float] | None:
    """Publish robot ``k``'s cycle 0 stamped ``stamp`` and return its answer if it came within 0.1 s."""
    driver.publish(k, 0, stamp)
    time.sleep(0.1)
    return driver.command_for(k, stamp)


@pytest.mark.parametrize("how", ["sigterm-robot", "sigint-ids", "sighup-flock-robot"])
def test_stop_signal_commands_zero_then_exits_0(how: str, tmp_path: Path,
                                                ros_env_factory: Callable[[int], ContextManager[None]]) -> None:
    import rclpy
    from rclpy.context import Context

    sig, robots, command = {
        "sigterm-robot": (signal.SIGTERM, [3], ["-m", "ld_flocking.node", "--robot", "3", "--ros-args",
                                                "-p", "max_sensing_age:=5.0"]),
        "sigint-ids": (signal.SIGINT, [4, 5], ["-m", "ld_flocking.node", "--ids", "4,5", "--ros-args",
                                               "-p", "max_sensing_age:=5.0"]),
        "sighup-flock-robot": (signal.SIGHUP, [6], ["-m", "flock_cli", "robot", "--id", "6", "--config",
                                                    str(tmp_path / "robot.yaml")]),
    }[how]
    (tmp_path / "robot.yaml").write_text(CONFIG, encoding="utf-8")
    with ros_env_factory(2 + ["sigterm-robot", "sigint-ids", "sighup-flock-robot"].index(how)):
        context = Context()
        rclpy.init(context=context)
        driver = Driver(context, robots, name="signal_driver")
        spinner = Spinner(context, [driver.node])
        proc = subprocess.Popen([sys.executable, *command], cwd=ROOT, env=dict(os.environ),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(lambda: all(driver.matched(k) for k in robots), 30.0, "the LD node process to match")
            for k in robots:  # re-sent until answered: the first messages may go out before both ends matched
                stamp = time.time_ns()
                answer = wait_for(lambda: resend(driver, k, stamp), 20.0, f"robot {k}'s first answer")
                assert (answer[2], answer[3]) != (0.0, 0.0)
            killed = time.monotonic()
            proc.send_signal(sig)
            status = proc.wait(timeout=10.0)
            err = proc.stderr.read() if proc.stderr else ""
            assert status == 0, err
            for k in robots:
                zero = wait_for(lambda: [c for c in driver.commands[k] if c[0] >= killed], 1.0, f"robot {k} stopped")
                assert (zero[-1][2], zero[-1][3]) == (0.0, 0.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            spinner.stop()
            driver.node.destroy_node()
            rclpy.try_shutdown(context=context)
