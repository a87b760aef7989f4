"""The latest ``/robot_<k>/status`` (flocking_interfaces/RobotStatus) of each robot, for ``TrialClient``.

Each LD node publishes its health every second and on every change of state; the watch subscribes
the robots it is told about (best effort, keep last 1: it matches a reliable or a best-effort
publisher, volatile or transient local) and keeps the last message of each as a plain dict.
"""
from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from flocking_interfaces.msg import RobotStatus
from flocking_ros.adapter import QUIET_SUB, SENSOR, stamp_ns

FIELDS = tuple(name for name in RobotStatus.get_fields_and_field_types() if name != "header")


def status_dict(msg: RobotStatus) -> dict[str, Any]:
    """Return a RobotStatus as a dict: its fields (no header) and ``stamp`` (ns of the robot's clock)."""
    out: dict[str, Any] = {name: getattr(msg, name) for name in FIELDS}
    out["stamp"] = stamp_ns(msg.header.stamp)
    return out


class RobotWatch:
    """Subscriptions to the robots' status topics on ``node`` and the latest status of each."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.subscribed: set[int] = set()
        self.latest: dict[int, dict[str, Any]] = {}

    def watch(self, robots: list[int]) -> None:
        """Subscribe ``/robot_<k>/status`` for each of ``robots`` not yet watched."""
        for k in robots:
            if k not in self.subscribed:
                self.subscribed.add(k)
                self.node.create_subscription(RobotStatus, f"/robot_{k}/status", self._on_status, SENSOR,
                                              event_callbacks=QUIET_SUB)

    def _on_status(self, msg: RobotStatus) -> None:
        entry = status_dict(msg)
        entry["received"] = time.monotonic()
        self.latest[int(msg.robot_id)] = entry

    def missing(self) -> list[int]:
        """Watched robots with no status yet."""
        return sorted(self.subscribed - set(self.latest))
