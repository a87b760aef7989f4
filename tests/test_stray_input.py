"""Stray input on the graph's domain cannot revive, freeze or misreport a robot; lost robots are named.

Real graphs (``flock_bringup.graph.Graph``: simulator, trial manager and LD nodes as processes, Fast DDS
on this host, a test-unique domain), driven by ``TrialClient`` and watched by a plain rclpy node that
also plays the stray publisher (a second simulator, a replayed bag):
- a failed robot stays failed when a sensing cycle 0 of another trial, or a replay of its own
  trial's cycle 0, reaches it: its commands stay zero and it counts the refusals;
- a well-formed range_bearing stamped 10^5 s ahead does not freeze a robot: it keeps answering;
- a robot whose LD node is killed mid-trial (supervision restarts it) is failed and named in the
  result, and the restarted node is held instead of rejoining;
- a trial whose robots never answer (their sensing never matches) does not run: aborted with the
  reason, on its line in ``results.jsonl``.
Every wait is bounded and waits on an event.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Callable

import pytest

TINY = str(Path(__file__).parent / "fixtures" / "tiny5.yaml")
FAILED = 2  # the robot failed by injection
WORKING = 0  # a robot that keeps working


def wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``predicate`` until it returns something truthy (returned); fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Observer:
    """A node of its own that watches robots' commands and statuses and publishes stray sensing."""

    def __init__(self, robots: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from flocking_interfaces.msg import (
            GoalBearing,
            IrReadings,
            Odometry2D,
            RangeBearingArray,
            RobotStatus,
            TrialState,
            WheelSpeeds,
        )
        from flocking_ros.adapter import RECORDER, STATUS, sensor_qos
        from flocking_ros.trial_tag import TRIAL_CURRENT, TRIAL_QOS

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("stray_observer", context=self.context)
        self.lock = threading.Lock()
        self.commands: dict[int, list[tuple[float, int, float, float]]] = {k: [] for k in range(robots)}
        self.status: dict[int, Any] = {}
        self.trial: Any = None
        self.pubs: dict[tuple[int, str], Any] = {}
        for k in range(robots):
            self.node.create_subscription(WheelSpeeds, f"/robot_{k}/cmd_wheels", self._command(k), RECORDER)
            self.node.create_subscription(RobotStatus, f"/robot_{k}/status", self._status(k), STATUS)
            for topic, kind in (("range_bearing", RangeBearingArray), ("goal_bearing", GoalBearing),
                                ("ir", IrReadings), ("odom", Odometry2D)):
                self.pubs[(k, topic)] = self.node.create_publisher(kind, f"/robot_{k}/{topic}", sensor_qos(0.25))
        self.node.create_subscription(TrialState, TRIAL_CURRENT, self._on_trial, TRIAL_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 (shut down under it)
            pass

    def _command(self, k: int) -> Callable[[Any], None]:
        from flocking_ros.adapter import stamp_ns

        def record(msg: Any) -> None:
            with self.lock:
                self.commands[k].append((time.monotonic(), stamp_ns(msg.header.stamp), msg.left, msg.right))
        return record

    def _status(self, k: int) -> Callable[[Any], None]:
        def record(msg: Any) -> None:
            with self.lock:
                self.status[k] = msg
        return record

    def _on_trial(self, msg: Any) -> None:
        with self.lock:
            self.trial = msg

    def state(self, k: int) -> Any:
        """Robot ``k``'s latest RobotStatus (None before one came)."""
        with self.lock:
            return self.status.get(k)

    def commands_since(self, k: int, since: float) -> list[tuple[float, int, float, float]]:
        """Robot ``k``'s commands received after ``since`` (time.monotonic())."""
        with self.lock:
            return [c for c in self.commands[k] if c[0] > since]

    def matched(self, k: int) -> bool:
        """Whether robot ``k``'s LD node subscribes to every stray sensing topic."""
        return all(self.pubs[(k, t)].get_subscription_count() > 0 for t in ("range_bearing", "goal_bearing", "ir",
                                                                            "odom"))

    def refused_after(self, k: int, count: int, send: Callable[[], None]) -> bool:
        """Send (``send``) until robot ``k``'s status counts more than ``count`` foreign inputs."""
        send()
        time.sleep(0.1)  # the status comes every status_period (1 s): a few sends per status
        status = self.state(k)
        return status is not None and status.inputs_foreign > count

    def stray_cycle(self, k: int, cycle: int, stamp_ns: int, trial: int) -> None:
        """Publish one well-formed sensing cycle for robot ``k`` (all four readings), as a stray source would."""
        from flocking_interfaces.msg import GoalBearing, IrReadings, Odometry2D, RangeBearingArray
        from flocking_ros.adapter import to_stamp

        msgs = {"range_bearing": RangeBearingArray(range=[0.5], bearing=[0.1], cycle=cycle, trial=trial),
                "goal_bearing": GoalBearing(bearing=0.0, trial=trial),
                "ir": IrReadings(range=[0.8] * 4, trial=trial),
                "odom": Odometry2D(x=1.0, y=1.0, heading=0.0, trial=trial)}
        for topic, msg in msgs.items():
            msg.header.stamp = to_stamp(stamp_ns)
            self.pubs[(k, topic)].publish(msg)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=5)


def _run_in_thread(world: str, box: dict, under_way: threading.Event, at: float, **kw: Any) -> threading.Thread:
    """Run a trial from a client of its own in a thread; ``under_way`` is set at ``at`` s of trial time."""
    from trial_manager.client import TrialClient

    def feedback(msg: Any) -> None:
        if msg.sim_time >= at:
            under_way.set()

    def run() -> None:
        try:
            with TrialClient(timeout=30.0) as other:
                box["outcome"] = other.run_trial(world=world, feedback=feedback, **kw)
        except Exception as error:  # noqa: BLE001 - the test asserts on it
            box["error"] = error
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def _start(config: Any) -> tuple[Any, Any]:
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    graph = Graph(config).start()
    client = TrialClient(timeout=30.0)
    try:
        client.wait_ready(5, timeout=90.0)
    except Exception:
        client.close()
        graph.stop()
        raise
    return graph, client


def test_stray_sensing_cannot_revive_a_failed_robot_nor_freeze_a_working_one(ros_env_factory: Any,
                                                                             tmp_path: Path) -> None:
    from flock_bringup.graph import GraphConfig

    # tiny5 with B 13 m from A: the slow flock is still on its way when the strays are done, however fast the graph
    far = tmp_path / "worlds" / "far5.yaml"
    far.parent.mkdir()
    far.write_text(Path(TINY).read_text().replace("name: tiny5", "name: far5").replace("arena_side: 4.0",
                   "arena_side: 12.0").replace("corner: [2.8, 2.8]", "corner: [10.8, 10.8]").replace(
                   "{x: 2.0, y: 2.0, radius: 0.24}", "{x: 6.0, y: 6.0, radius: 0.24}"))
    with ros_env_factory(61):
        graph, client = _start(GraphConfig(world=str(far), record_dir=str(tmp_path), watchdog_timeout=3.0,
                                           log_dir=str(tmp_path / "logs")))
        observer = Observer(5)
        try:
            box: dict = {}
            under_way = threading.Event()
            from flocking_core.ld.params import LDParams

            slow = LDParams(V=0.05)
            runner = _run_in_thread(str(far), box, under_way, 2.0, theta=0.0, seed=4, timeout=600.0, wall_timeout=900.0,
                                    params=slow)
            assert under_way.wait(timeout=90)
            assert client.inject_failure(FAILED).success
            wait_for(lambda: (s := observer.state(FAILED)) is not None and s.state == "failed", 10.0,
                     f"robot {FAILED} failed")
            trial = wait_for(lambda: observer.trial, 5.0, "the current trial").trial
            failed_at = time.monotonic()
            assert wait_for(lambda: observer.matched(FAILED) and observer.matched(WORKING), 10.0, "matching")
            for tag in (0, 12345):  # a simulator of another graph (no manager, or its own)
                refused = observer.state(FAILED).inputs_foreign
                wait_for(lambda: observer.refused_after(FAILED, refused, lambda: observer.stray_cycle(
                    FAILED, 0, 100_000_000, tag)), 20.0, f"the strays of trial {tag} refused")
            for _ in range(5):
                observer.stray_cycle(FAILED, 0, 100_000_000, trial)  # this trial's own cycle 0 replayed
            working = observer.state(WORKING).inputs_foreign
            last = observer.commands_since(WORKING, 0.0)[-1][1]  # the stamp of its latest cycle (sim time)
            wait_for(lambda: observer.refused_after(WORKING, working, lambda: observer.stray_cycle(
                WORKING, 5, last + 100_000 * 10**9, trial)), 20.0, "the future stamp refused")  # 10^5 s ahead
            sent = time.monotonic()
            wait_for(lambda: len(observer.commands_since(WORKING, sent)) >= 5 or "outcome" in box, 120.0,
                     "robot 0 still answering")
            assert observer.commands_since(WORKING, sent), f"robot 0 answered nothing after the stray: {box}"
            runner.join(timeout=600)
            assert "error" not in box, box.get("error")
            outcome = box["outcome"]
            assert observer.state(FAILED).state in ("failed", "stale")  # never running again in that trial
            assert all((c[2], c[3]) == (0.0, 0.0) for c in observer.commands_since(FAILED, failed_at))
            assert outcome.robots[FAILED]["failed"] and outcome.robots[FAILED]["failure_cause"] == "injected"
            assert outcome.failures == 1 and outcome.T > 5.0  # robot 0 never froze: no watchdog stop
            assert not outcome.robots[WORKING]["failed"]
            line = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])
            assert line["trial_id"] == trial and line["status"] in ("completed", "timed out")
        finally:
            observer.close()
            client.close()
            graph.stop()


def test_a_robot_whose_ld_node_restarts_mid_trial_is_named_and_held(ros_env_factory: Any, tmp_path: Path) -> None:
    from flock_bringup.graph import GraphConfig

    config = GraphConfig(world=TINY, mode="realtime", watchdog_timeout=1.0, solo_robots=(3,),
                         log_dir=str(tmp_path / "logs"))
    with ros_env_factory(62):
        graph, client = _start(config)
        observer = Observer(5)
        try:
            box: dict = {}
            under_way = threading.Event()
            runner = _run_in_thread(TINY, box, under_way, 2.0, theta=0.0, seed=6, timeout=14.0, wall_timeout=120.0)
            assert under_way.wait(timeout=90)
            graph.kill("ld_node_3")  # restarted by supervision
            runner.join(timeout=180)
            assert "error" not in box, box.get("error")
            outcome = box["outcome"]
            assert outcome.robots[3]["failed"], outcome.message
            assert outcome.robots[3]["failure_cause"] in ("restarted", "lost contact")
            assert "robot 3" in outcome.message
            assert sum(r["failed"] for r in outcome.robots) == 1
            assert graph.restarts("ld_node_3") >= 1
        finally:
            observer.close()
            client.close()
            graph.stop()


def test_a_trial_whose_robots_never_answer_does_not_run(ros_env_factory: Any, tmp_path: Path) -> None:
    """A simulator offering no sensing deadline: LD nodes (requesting one) never match, so nobody answers."""
    from flock_bringup.graph import GraphConfig
    from trial_manager.client import TrialRejected

    config = GraphConfig(world=TINY, record_dir=str(tmp_path), watchdog_timeout=1.0, log_dir=str(tmp_path / "logs"),
                         extra_sim={"sensing_deadline": 0.0})
    with ros_env_factory(63):
        graph, client = _start(config)
        try:
            with pytest.raises(TrialRejected) as caught:
                client.run_trial(world=TINY, theta=0.0, seed=5, timeout=60.0, wall_timeout=120.0)
            reason = str(caught.value)
            assert "all 5 robots failed before any moved" in reason and "watchdog x5" in reason, reason
            line = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])
            assert line["status"] == "aborted" and "before any moved" in line["message"] and line["seed"] == 5
        finally:
            client.close()
            graph.stop()
