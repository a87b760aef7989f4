"""The trial manager's watch on the robots' LD nodes during a trial: held nodes and lost contact.

Every LD node publishes its RobotStatus on ``/robot_<k>/status`` at least every ``status_period``
(1 s by default) and at every state change. During a trial a working robot is failed
- cause ``restarted`` when its status says ``held`` in this trial: its LD node (re)started while the
  trial ran and is held at zero until the next trial (``ld_flocking.trial``);
- cause ``lost contact`` when no status of it came for ``contact_timeout`` wall seconds. Only robots
  whose LD node has been heard from since this manager started are watched this way (a graph whose
  robots publish no status is left to the simulator's watchdog).
Each such failure is named in the trial's notes.
"""
from __future__ import annotations

import functools
import time

from rclpy.node import Node

from flocking_interfaces.msg import RobotStatus
from flocking_ros.adapter import QUIET_SUB, STATUS

CONTACT_CAUSES = ("restarted", "lost contact")


class RobotContact:
    """The latest RobotStatus of each of ``robots`` robots, seen from the trial manager ``node``."""

    def __init__(self, node: Node, robots: int) -> None:
        self.heard = [-1.0] * robots  # time.monotonic() of each robot's latest status (-1: never)
        self.held_in = [0] * robots  # the trial id in which each robot's latest status said held (0: not held)
        self.states = [""] * robots  # each robot's latest state ('' before its first status)
        self.trial = 0  # the trial being watched (0: none)
        self.since = 0.0  # time.monotonic() when the watch began
        self.reported: set[int] = set()
        self.notes: list[str] = []
        for k in range(robots):
            node.create_subscription(RobotStatus, f"/robot_{k}/status", functools.partial(self._on_status, k),
                                     STATUS, event_callbacks=QUIET_SUB)

    def _on_status(self, robot: int, msg: RobotStatus) -> None:
        self.heard[robot] = time.monotonic()
        self.held_in[robot] = int(msg.trial) if msg.state == "held" else 0
        self.states[robot] = str(msg.state)

    def start(self, trial: int) -> None:
        """Watch the robots during ``trial`` (from now)."""
        self.trial, self.since = trial, time.monotonic()
        self.reported, self.notes = set(), []

    def stop(self) -> None:
        """Stop watching (the trial is over)."""
        self.trial = 0

    def silent(self, seconds: float) -> list[int]:
        """Return the robots whose LD node sent no status in the last ``seconds`` wall s (or never)."""
        now = time.monotonic()
        return [k for k, heard in enumerate(self.heard) if heard < 0 or now - heard > seconds]

    def stalled(self, limit: float) -> str:
        """Why robots may not answer, from their LD nodes: silent for ``limit`` s, or without sensing."""
        silent = self.silent(limit)
        stale = [k for k, state in enumerate(self.states) if state == "stale" and k not in silent]
        notes = [f"no status for {limit:g} s from the LD nodes of robots {silent}"] if silent else []
        if stale:
            notes.append(f"the LD nodes of robots {stale} have no sensing (stale): the pose source does not "
                         "deliver it (the tracker sees none of them?)" if len(stale) == len(self.states) else
                         f"the LD nodes of robots {stale} have no sensing (stale)")
        return "; ".join(notes)

    def due(self, failed: list[bool], node: Node) -> list[tuple[int, str]]:
        """Return (robot, cause) for each robot not ``failed`` to fail now (``node``'s ``contact_timeout``, 0 = off)."""
        if not self.trial:
            return []
        timeout = float(node.get_parameter("contact_timeout").value)
        now = time.monotonic()
        due = []
        for robot, heard in enumerate(self.heard[:len(failed)]):
            if failed[robot] or robot in self.reported:
                continue
            if self.held_in[robot] == self.trial:
                due.append((robot, "restarted"))
                self.notes.append(f"robot {robot}: its LD node restarted during the trial and was held at zero "
                                  "(failed, cause restarted)")
            elif timeout > 0 and heard >= 0 and now - max(heard, self.since) > timeout:
                due.append((robot, "lost contact"))
                self.notes.append(f"robot {robot}: no status from its LD node for {now - max(heard, self.since):.1f} s "
                                  "(failed, cause lost contact)")
        self.reported.update(robot for robot, _ in due)
        return due
