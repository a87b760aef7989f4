"""The running trial, driven cycle by cycle by the simulator's ``/sim/cycle`` ticks.

For every tick of the trial it applies the watchdog's stops, ends the cycle in the core's
``TrialBook`` (paths, entries into B, the end condition), publishes ``/trial/status`` and the
action's feedback every ``feedback_every`` cycles, applies the failures of the next cycle (injected,
then random, each announced on ``/trial/failures``), adds the spread, and answers on ``/sim/go``.
A tick of another trial (stamp not on this trial's grid) is ignored; a repeated tick (our answer
was lost) is answered again. The simulator watchdog aborts the trial when no tick came for
``sim_timeout`` wall seconds. ``feedback_every`` and ``sim_timeout`` are the node's ROS parameters.
While a trial runs ``heartbeat`` (on a steady timer of the node) keeps ``/trial/status`` going at
least every ``HEARTBEAT`` wall seconds, also while the simulator is slow or silent, so a client can
tell a slow trial from a trial manager that is gone. The simulator's per-robot counts of clamped
and rejected commands are kept from the trial's last tick (``clamped``, ``rejected``).
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.task import Future

from flocking_core.trial.book import TrialBook
from flocking_interfaces.action import RunTrial
from flocking_interfaces.msg import CycleGo, FailureEvent, SimCycle, TrialStatus
from flocking_ros.adapter import QUIET_PUB, QUIET_SUB, RELIABLE, seconds_to_ns, stamp_ns, to_stamp

from .errors import TrialError
from .waiting import SteadyWait

WATCHDOG_PERIOD = 0.2  # s (wall) between two checks of the simulator watchdog
HEARTBEAT = 0.5  # s (wall): /trial/status at least this often while a trial runs


class CycleDriver:
    """The book of the running trial (None between trials) and its exchange with the simulator."""

    def __init__(self, node: Node, dt: float, wait: SteadyWait) -> None:
        self.node = node
        self.dt = dt  # s of simulated time per cycle
        self.dt_ns = seconds_to_ns(dt)
        self.wait = wait
        self.go_pub = node.create_publisher(CycleGo, "/sim/go", RELIABLE, event_callbacks=QUIET_PUB)
        self.failure_pub = node.create_publisher(FailureEvent, "/trial/failures", RELIABLE, event_callbacks=QUIET_PUB)
        self.status_pub = node.create_publisher(TrialStatus, "/trial/status", RELIABLE, event_callbacks=QUIET_PUB)
        node.create_subscription(SimCycle, "/sim/cycle", self._on_cycle, RELIABLE, event_callbacks=QUIET_SUB)
        self.book: TrialBook | None = None
        self.goal_handle: Any = None
        self.injected: list[int] = []  # robots to fail at the next cycle, in request order
        self.done: Future | None = None  # result: "" when the trial ended, else why it was aborted
        self.start_ns = 0  # stamp of the start poses (ns of simulated time)
        self.last_tick = 0.0  # time.perf_counter() of the last tick
        self.last_go: CycleGo | None = None
        self.prev_x = self.prev_y = np.empty(0)
        self.status_sent = 0.0  # time.perf_counter() of the last /trial/status
        self.clamped: list[int] = []  # per robot: commands the simulator clipped (the trial's last tick)
        self.rejected: list[int] = []  # per robot: commands the simulator ignored (not finite)

    async def drive(self, book: TrialBook, poses: np.ndarray, start_ns: int, goal_handle: Any) -> float:
        """Run ``book`` from the start poses (n, 3) stamped ``start_ns`` until it ends; its wall time (s).

        Raises TrialError when the simulator watchdog aborts the trial.
        """
        self.prev_x = poses[:, 0].copy()
        self.prev_y = poses[:, 1].copy()
        self.clamped = [0] * book.n
        self.rejected = [0] * book.n
        self.done = Future()
        self.book = book
        self.goal_handle = goal_handle
        self.start_ns = start_ns
        wall_start = time.perf_counter()
        self._begin(poses, start_ns, 0)
        self.last_tick = time.perf_counter()
        watchdog = self.wait.timer(WATCHDOG_PERIOD, self._check_sim)
        try:
            message = await self.done
        finally:
            self.node.destroy_timer(watchdog)
        if message:
            raise TrialError(message)
        return time.perf_counter() - wall_start

    def clear(self) -> None:
        """Forget the finished (or aborted) trial."""
        self.book = None
        self.done = None
        self.injected = []

    def inject(self, robot: int, robots: int) -> tuple[bool, str]:
        """Fail ``robot`` at the next cycle of the running trial; (accepted, message).

        ``robots`` is the graph's robot count (0 = unknown) to refuse an unknown id between trials.
        """
        book = self.book
        n = book.n if book is not None else robots
        if n and robot >= n:
            return False, f"robot {robot} does not exist (robots 0..{n - 1})"
        if book is None:
            return False, "no trial is running"
        if book.failed[robot] or robot in self.injected:
            return False, f"robot {robot} has already failed"
        self.injected.append(int(robot))
        return True, f"robot {robot} fails at the next cycle"

    def _stamp(self, step: int) -> int:
        """Return the stamp (ns of simulated time) of cycle ``step`` of the running trial."""
        return self.start_ns + step * self.dt_ns

    def _begin(self, poses: np.ndarray, stamp: int, cycle: int) -> None:
        """Failures due at this cycle (injected, then random), spread, and /sim/go."""
        book = self.book
        assert book is not None
        failed = []
        for robot in self.injected:
            if book.fail(robot):
                failed.append(robot)
                self._announce(robot, "injected", stamp)
        self.injected = []
        for robot in book.begin_cycle(poses):
            failed.append(robot)
            self._announce(robot, "random", stamp)
        self._go(stamp, cycle, failed, False)

    def _go(self, stamp: int, cycle: int, failed: list[int], stop: bool) -> None:
        go = CycleGo(cycle=cycle, failed=failed, stop=stop)
        go.header.stamp = to_stamp(stamp)
        self.last_go = go
        self.go_pub.publish(go)

    def _announce(self, robot: int, cause: str, stamp: int) -> None:
        event = FailureEvent(robot_id=robot, cause=cause)
        event.header.stamp = to_stamp(stamp)
        self.failure_pub.publish(event)

    def _on_cycle(self, msg: SimCycle) -> None:
        book = self.book
        if book is None or self.done is None or self.done.done():
            return
        stamp = stamp_ns(msg.header.stamp)
        if stamp != self._stamp(msg.cycle):
            return  # stale: another trial's tick
        if msg.cycle == book.step and self.last_go is not None:
            self.go_pub.publish(self.last_go)  # the simulator ticked again: our answer was lost
            return
        if msg.cycle != book.step + 1:
            return
        self.last_tick = time.perf_counter()
        for robot in msg.stopped:
            book.fail(int(robot))
        if len(msg.clamped_commands) == book.n and len(msg.rejected_commands) == book.n:
            self.clamped = [int(c) for c in msg.clamped_commands]
            self.rejected = [int(c) for c in msg.rejected_commands]
        x = np.frombuffer(msg.x, dtype=np.float64)
        y = np.frombuffer(msg.y, dtype=np.float64)
        before = np.stack([self.prev_x, self.prev_y], axis=1)
        after = np.stack([x, y], axis=1)
        finished = book.end_cycle(before, after)
        self.prev_x, self.prev_y = x, y
        if book.step % int(self.node.get_parameter("feedback_every").value) == 0 or finished:
            self.publish_status(book, running=not finished)
        if finished or (self.goal_handle is not None and self.goal_handle.is_cancel_requested):
            self._go(stamp, msg.cycle, [], True)
            self.done.set_result("")
            return
        self._begin(after, stamp, msg.cycle)

    def publish_status(self, book: TrialBook, running: bool, feedback: bool = True) -> None:
        """Publish ``/trial/status`` of ``book`` and, while it runs and ``feedback``, the action's feedback."""
        working = int(book.n - book.failed.sum())
        status = TrialStatus(sim_time=book.step * self.dt, robots_in_goal=int(book.entered.sum()),
                             failures=int(book.failed.sum()), working=working, running=running)
        status.header.stamp = to_stamp(self._stamp(book.step))
        self.status_pub.publish(status)
        self.status_sent = time.perf_counter()
        if self.goal_handle is not None and running and feedback:
            self.goal_handle.publish_feedback(RunTrial.Feedback(
                sim_time=status.sim_time, robots_in_goal=status.robots_in_goal, failures=status.failures,
                working=working))

    def heartbeat(self) -> None:
        """Publish ``/trial/status`` if none went out for ``HEARTBEAT`` wall s (a trial is running)."""
        if time.perf_counter() - self.status_sent < HEARTBEAT:
            return
        running = self.done is None or not self.done.done()
        if self.book is not None:
            self.publish_status(self.book, running=running, feedback=False)
        else:  # setting the trial up (LD parameters, reposition): nothing scored yet
            self.status_pub.publish(TrialStatus(running=running))
            self.status_sent = time.perf_counter()

    def _check_sim(self) -> None:
        """Abort the trial when the simulator sent no tick for ``sim_timeout`` wall seconds (the watchdog)."""
        if self.done is None or self.done.done() or self.book is None:
            return
        limit = float(self.node.get_parameter("sim_timeout").value)
        if time.perf_counter() - self.last_tick > limit:
            self.done.set_result(f"the simulator sent no cycle for {limit:g} s (cycle {self.book.step})")

    def stop_sim(self) -> None:
        """Tell the simulator to stop the running trial (an abort)."""
        if self.book is not None:
            self._go(self._stamp(self.book.step), self.book.step, [], True)
