"""The running trial, driven cycle by cycle by the poses it is scored from (``/robot_poses``).

Whoever publishes ``/robot_poses`` (simulator or tracker) paces the trial: the first message at or
after the start that sees every robot is cycle 0; each later one ends a cycle (its offset from cycle
0 in cycles; a repeat is answered again; cycles skipped in real time end without motion). Per frame:
the simulator watchdog's stops (named in its ``/sim/cycle`` tick), robots unseen for ``lost_timeout``
s failed (cause ``lost``) and, with ``stall_timeout`` > 0, robots seen not to move for that long failed
(cause ``stalled``), the ``TrialBook`` cycle, status and feedback, the next cycle's failures (injected,
then random), the spread, and the go on ``/sim/go``; every failure is announced on ``/trial/failures``
(``trial_manager.failures``, its only publisher). No frame for ``sim_timeout`` wall s aborts the trial (naming the
latest ``/diagnostics`` warning); ``heartbeat`` keeps ``/trial/status`` going. With ground truth on
``/sim/poses`` the trial is scored from it too (``trial_manager.truth``). Gos, failures and ticks carry
the trial's id; frames stamped over ``max_stamp_skew`` from this node's clock are refused; a trial
whose robots all failed (not by the task) before any moved is aborted.
"""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rclpy.task import Future

from flocking_core.trial.book import TrialBook
from flocking_interfaces.action import RunTrial
from flocking_interfaces.msg import CycleGo, SimCycle, TrialStatus
from flocking_ros.adapter import (
    CYCLE_GO,
    QUIET_PUB,
    QUIET_SUB,
    RELIABLE,
    ROBOT_POSES,
    poses_from_pose_array,
    seconds_to_ns,
    stamp_ns,
    to_stamp,
)
from flocking_ros.throttle import RateLimitedLog
from flocking_ros.trial_tag import skew_error

from .contact import RobotContact
from .errors import TrialError
from .failures import TrialFailures
from .source_watch import SourceWatch
from .truth import GroundTruth
from .waiting import SteadyWait

WATCHDOG_PERIOD = 0.2  # s (wall) between two checks of the source watchdog
HEARTBEAT = 0.5  # s (wall): /trial/status at least this often while a trial runs
START_MATCH_M = 0.15  # m: a teleported trial starts with a frame that sees every robot this near its placed pose
STALL_HELP = ("fail a working robot the pose source sees neither move nor turn for this many s of frame time (cause "
              "stalled: a base that stopped answering, e.g. a Scout whose link went down); 0 = never (flock lab: 5)")
MOVED_M = 0.01  # m: a robot this far from its start pose has moved (a trial whose robots all failed before: aborted)

PoseListener = Callable[[int, np.ndarray], None]  # (stamp ns, poses (n, 3) NaN = not seen)


class CycleDriver:
    """The book of the running trial (None between trials) and its exchange with the pose source."""

    def __init__(self, node: Node, dt: float, wait: SteadyWait, robots: int) -> None:
        self.node = node
        self.dt = dt  # s of simulated time per cycle
        self.dt_ns = seconds_to_ns(dt)
        self.wait = wait
        self.go_pub = node.create_publisher(CycleGo, CYCLE_GO, RELIABLE, event_callbacks=QUIET_PUB)
        self.failures = TrialFailures(node)
        self.status_pub = node.create_publisher(TrialStatus, "/trial/status", RELIABLE, event_callbacks=QUIET_PUB)
        node.create_subscription(PoseArray, ROBOT_POSES, self._on_poses, RELIABLE, event_callbacks=QUIET_SUB)
        node.create_subscription(SimCycle, "/sim/cycle", self._on_sim_cycle, RELIABLE, event_callbacks=QUIET_SUB)
        self.source = SourceWatch(node)
        self.truth = GroundTruth(node, self.dt_ns)
        self.contact = RobotContact(node, robots)
        self.refused = RateLimitedLog(node.get_logger().warning)
        self.max_skew = float(node.get_parameter("max_stamp_skew").value)  # s (read-only)
        self.listeners: list[PoseListener] = []  # e.g. the driving repositioner: every /robot_poses message
        self.book: TrialBook | None = None
        self.goal_handle: Any = None
        self.done: Future | None = None  # result: "" when the trial ended, else why it was aborted
        self.start_ns = 0  # the first frame stamped at or after this is cycle 0 (ns)
        self.placed: np.ndarray | None = None  # the teleported start poses (n, 3), None when driven
        self.zero_ns = -1  # stamp of cycle 0 (ns); -1 before it came
        self.last_frame = 0.0  # time.perf_counter() of the last new frame (or of the start)
        self.last_go: CycleGo | None = None
        self.previous = np.empty((0, 3))  # the poses that ended the last cycle (held where not seen)
        self.start = np.empty((0, 3))  # the poses of cycle 0
        self.scored: tuple[np.ndarray, bool] = (np.empty((0, 3)), False)  # the last cycle's frame, and if it had one
        self.status_sent = 0.0  # time.perf_counter() of the last /trial/status
        self.clamped: list[int] = []  # per robot: commands the simulator clipped (the trial's last tick)
        self.rejected: list[int] = []  # per robot: commands the simulator ignored (not finite)

    async def drive(self, book: TrialBook, start_ns: int, goal_handle: Any, placed: np.ndarray | None = None,
                    trial: int = 0) -> float:
        """Run ``book`` (trial id ``trial``) from the first frame stamped at or after ``start_ns`` to its end.

        Returns its wall time (s). With ``placed`` (n, 3, the teleported poses) cycle 0 is the first such
        frame that sees every robot within ``START_MATCH_M`` of them (not a tracker's frame of old tracks).

        Raises TrialError when the source watchdog aborts the trial.
        """
        self.clamped, self.rejected = [0] * book.n, [0] * book.n
        self.failures.start(book.n, trial)
        self.done = Future()
        self.book, self.goal_handle = book, goal_handle
        self.contact.start(trial)
        self.start_ns, self.zero_ns, self.placed = start_ns, -1, placed
        wall_start = self.last_frame = time.perf_counter()
        watchdog = self.wait.timer(WATCHDOG_PERIOD, self._check_source)
        try:
            message = await self.done
        finally:
            self.node.destroy_timer(watchdog)
            self.contact.stop()
        if message:
            raise TrialError(message)
        return time.perf_counter() - wall_start

    def clear(self) -> None:
        """Forget the finished (or aborted) trial."""
        self.book, self.done, self.failures.due = None, None, []
        self.contact.stop()

    def inject(self, robot: int, robots: int) -> tuple[bool, str]:
        """Fail ``robot`` at the next cycle of the running trial (``robots`` in the graph); (accepted, message)."""
        return self.failures.inject(self.book, robot, robots)

    def _stamp(self, step: int) -> int:
        return self.zero_ns + step * self.dt_ns  # the nominal stamp (ns) of cycle ``step``

    def _begin(self, poses: np.ndarray, stamp: int, cycle: int) -> None:
        """Failures due at this cycle (injected, then random), spread, the go; then the cycle queued for the truth."""
        book = self.book
        assert book is not None
        failed = self.failures.apply_due(book, stamp)
        failed += self.failures.random(book.begin_cycle(poses), stamp)
        self._go(stamp, cycle, failed, False)  # first: the true score's replay is not on the cycle's path
        scored, frame = self.scored
        self.truth.record("first" if book.step == 0 else "cycle", stamp, scored, frame, book)

    def _go(self, stamp: int, cycle: int, failed: list[int], stop: bool) -> None:
        go = CycleGo(cycle=cycle, failed=failed, stop=stop, trial=self.failures.trial)
        go.header.stamp = to_stamp(stamp)
        self.last_go = go
        self.go_pub.publish(go)

    def _on_sim_cycle(self, msg: SimCycle) -> None:
        """Take the simulator's tick: its watchdog's stops and the command counts (the poses end the cycle)."""
        book = self.book
        if book is None or self.zero_ns < 0 or msg.trial != self.failures.trial:
            return  # no trial, or another trial's tick
        if stamp_ns(msg.header.stamp) < self.zero_ns:
            return
        self.failures.stops.extend(int(r) for r in msg.stopped if r < book.n)
        if len(msg.clamped_commands) == book.n and len(msg.rejected_commands) == book.n:
            self.clamped = [int(c) for c in msg.clamped_commands]
            self.rejected = [int(c) for c in msg.rejected_commands]

    def _on_poses(self, msg: PoseArray) -> None:
        stamp = stamp_ns(msg.header.stamp)
        skew = skew_error(stamp, self.node.get_clock().now().nanoseconds, self.max_skew)
        if skew:
            self.refused.emit(f"refused a frame on {ROBOT_POSES}: {skew}")
            return
        raw = poses_from_pose_array(msg)
        for listener in self.listeners:
            listener(stamp, raw)
        book = self.book
        if book is None or self.done is None or self.done.done():
            return
        poses = self.source.usable(raw, book.n, book.world.arena_side)
        if poses is None:
            return
        if self.zero_ns < 0:
            if stamp >= self.start_ns and self._at_start(poses):
                self._first_frame(stamp, poses)
            return
        cycle = int(round((stamp - self.zero_ns) / self.dt_ns))
        if cycle <= book.step:
            if cycle == book.step and self.last_go is not None:
                self.go_pub.publish(self.last_go)  # the same frame again: our answer was lost
            return
        now = time.perf_counter()
        self.source.frame(cycle, now - self.last_frame)
        self.last_frame = now
        self._end_cycles(cycle, stamp, poses)

    def _at_start(self, poses: np.ndarray) -> bool:
        """Whether a frame sees every robot (at its teleported pose, if any): cycle 0 of the trial."""
        if not np.all(np.isfinite(poses)):
            return False
        return self.placed is None or bool(np.all(np.hypot(*(poses[:, :2] - self.placed[:, :2]).T) <= START_MATCH_M))

    def _first_frame(self, stamp: int, poses: np.ndarray) -> None:
        """Cycle 0: the trial's start poses (every robot seen)."""
        assert self.book is not None
        self.zero_ns = stamp
        self.last_frame = time.perf_counter()
        self.source.start(self.book.n)
        self.previous = self.start = poses.copy()
        self.book.mark_start(self.previous)
        self.truth.start(TrialBook(self.book.world, self.book.spec, self.dt, self.book.task))  # the true score
        self.scored = (poses, True)
        self._begin(self.previous, stamp, 0)

    def _end_cycles(self, cycle: int, stamp: int, poses: np.ndarray) -> None:
        """End every cycle up to ``cycle`` (the skipped ones without motion) with the frame ``poses``."""
        book = self.book
        assert book is not None and self.done is not None
        while book.step + 1 < cycle:  # cycles without a frame (real time): nobody is seen to move
            if self._end_one(self._stamp(book.step + 1), self.previous, frame=False):
                return
            self._begin(self.previous, self._stamp(book.step), book.step)
        if self._end_one(stamp, poses, frame=True):
            return
        self._begin(self.previous, stamp, cycle)

    def _end_one(self, stamp: int, poses: np.ndarray, frame: bool) -> bool:
        """End one cycle at ``stamp`` with ``poses`` (NaN = not seen); True when the trial is over (stopped)."""
        book = self.book
        assert book is not None and self.done is not None
        self.failures.apply_stops(book, stamp)
        seen = np.all(np.isfinite(poses), axis=1)
        self._check_lost(seen, stamp, poses)
        after = np.where(seen[:, None], poses, self.previous)
        finished = book.end_cycle(self.previous, after)
        self.scored = (poses, frame)
        self.previous = after
        moved = bool(np.any(np.hypot(*(after[:, :2] - self.start[:, :2]).T) >= MOVED_M))
        if self.failures.only_graph_causes_at_start(book, moved):
            self.done.set_result(f"all {book.n} robots failed before any moved (causes: {self.failures.counts()}): "
                                 "the trial could not start")
            return True
        if book.step % int(self.node.get_parameter("feedback_every").value) == 0 or finished:
            self.publish_status(book, running=not finished)
        if finished or (self.goal_handle is not None and self.goal_handle.is_cancel_requested):
            self.truth.record("end", stamp, poses, frame, book)
            self._go(stamp, book.step, [], True)
            self.done.set_result("")
            return True
        return False

    def _check_lost(self, seen: np.ndarray, stamp: int, poses: np.ndarray) -> None:
        """Fail each working robot unseen for ``lost_timeout`` s or still for ``stall_timeout`` s (frame time)."""
        assert self.book is not None
        t, get = (stamp - self.zero_ns) / 1e9, self.node.get_parameter
        limit, stall = float(get("lost_timeout").value), float(get("stall_timeout").value)
        for robot in self.source.newly_lost(seen, t, self.book.failed, limit):
            self.failures.fail(self.book, robot, "lost", stamp)
            self.node.get_logger().warning(f"robot {robot} not seen by the pose source for {limit:g} s: failed "
                                           "(cause lost) for the rest of the trial")
        for robot in self.source.newly_stalled(poses, seen, t, self.book.failed, stall):
            self.failures.fail(self.book, robot, "stalled", stamp)
            self.node.get_logger().warning(f"robot {robot} has not moved in the tracked poses for {stall:g} s while "
                                           "working (its base stopped answering?): failed (cause stalled)")

    def publish_status(self, book: TrialBook, running: bool, feedback: bool = True) -> None:
        """Publish ``/trial/status`` of ``book`` and, while it runs and ``feedback``, the action's feedback."""
        working = int(book.n - book.failed.sum())
        status = TrialStatus(sim_time=book.step * self.dt, robots_in_goal=int(book.entered.sum()),
                             failures=int(book.failed.sum()), working=working, running=running)
        status.header.stamp = to_stamp(max(self._stamp(book.step), 0))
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
        if self.book is not None and self.zero_ns >= 0:
            self.publish_status(self.book, running=running, feedback=False)
        else:  # setting the trial up (LD parameters, reposition): nothing scored yet
            self.status_pub.publish(TrialStatus(running=running))
            self.status_sent = time.perf_counter()

    def _check_source(self) -> None:
        """Abort the trial when no new frame came for ``sim_timeout`` wall seconds (the watchdog)."""
        if self.done is None or self.done.done() or self.book is None:
            return
        if self.zero_ns >= 0:  # robots whose LD node restarted or went silent fail at the next cycle
            self.failures.due += self.contact.due(self.failures.failed_or_due(self.book), self.node)
        limit = float(self.node.get_parameter("sim_timeout").value)
        if time.perf_counter() - self.last_frame > limit:
            where = f"cycle {self.book.step}" if self.zero_ns >= 0 else "before cycle 0"
            warning, stalled = self.source.warning, self.contact.stalled(limit)
            note = f"; latest diagnostics warning: {warning}" if warning else ""
            note += f"; {stalled}" if stalled else ""
            self.done.set_result(f"no poses on {ROBOT_POSES} for {limit:g} s ({where}): the simulator, the tracker "
                                 f"or the camera stopped{note}")

    def stop_sim(self) -> None:
        """Tell the simulator (and the tracker) to stop the running trial (an abort)."""
        if self.book is not None:
            self._go(max(self._stamp(self.book.step), self.start_ns), self.book.step, [], True)
