"""``TrackerClient``: the tracker from a script or ``flock tracker``, without rclpy in sight.

    with TrackerClient() as tracker:
        ok, report = tracker.reset()          # initialise the tracks from the newest frame (the node's ~/reset)
        status = tracker.status()             # the tracker's diagnostics and its newest tracks

It has its own rclpy context (no signal handlers: the caller keeps Ctrl-C). Every wait is bounded:
a tracker that is not running is a ``TimeoutError`` naming what did not answer.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from flocking_ros.adapter import CLIENT, LATCHED

from .settings import NODE_NAME

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
STATES = {0: "TRACKED", 1: "COASTING", 2: "LOST"}


@dataclass
class TrackerStatus:
    """The tracker's latest diagnostics (level name, message, key/values) and tracks (state name per robot)."""

    level: str
    message: str
    values: dict[str, str] = field(default_factory=dict)
    tracks: list[str] = field(default_factory=list)
    detections: int = -1

    def describe(self) -> str:
        """Return the few lines ``flock tracker status`` prints."""
        keys = ("fps", "latency_p50_ms", "latency_p99_ms", "frames", "refused_frames", "skipped_frames", "detections",
                "extra_detections", "lost_tracks", "coasting_tracks")
        lines = [f"{NODE_NAME}: {self.level}: {self.message}",
                 "  " + ", ".join(f"{k} {self.values[k]}" for k in keys if k in self.values)]
        if self.values.get("last_error"):
            lines.append(f"  last refused frame: {self.values['last_error']}")
        if self.tracks:
            lines.append("  tracks: " + ", ".join(f"{k} {s}" for k, s in enumerate(self.tracks)))
        return "\n".join(lines)


def status_of(status: DiagnosticStatus) -> TrackerStatus:
    """Return the TrackerStatus of one ``DiagnosticStatus`` of the tracker."""
    level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
    return TrackerStatus(LEVELS.get(level, str(level)), status.message, {v.key: v.value for v in status.values})


class TrackerClient:
    """A small facade over the tracker node's ``~/reset``, ``/diagnostics`` and ``/tracker/tracks``."""

    def __init__(self, timeout: float = 10.0, on_status: Callable[[TrackerStatus], None] | None = None) -> None:
        self.timeout = timeout
        self.on_status = on_status
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("tracker_client", context=self.context, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.reset_client = self.node.create_client(Trigger, f"/{NODE_NAME}/reset")
        self.latest: TrackerStatus | None = None
        self.tracks: dict[str, Any] | None = None
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, CLIENT)
        self.node.create_subscription(String, "/tracker/tracks", self._on_tracks, LATCHED)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == NODE_NAME:
                self.latest = status_of(status)
                if self.on_status is not None:
                    self.on_status(self.latest)

    def _on_tracks(self, msg: String) -> None:
        try:
            self.tracks = json.loads(msg.data)
        except ValueError:
            self.tracks = None

    def spin_until(self, done: Callable[[], bool], timeout: float | None = None) -> bool:
        """Spin until ``done()`` or ``timeout`` s (default: the client's); return ``done()``."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def reset(self) -> tuple[bool, str]:
        """Initialise the tracks from the newest frame; return (success, the node's report)."""
        if not self.reset_client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError(f"/{NODE_NAME}/reset is not available in {self.timeout:g} s: is the tracker running "
                               "on this ROS_DOMAIN_ID?")
        future = self.reset_client.call_async(Trigger.Request())
        if not self.spin_until(future.done):
            raise TimeoutError(f"/{NODE_NAME}/reset did not answer in {self.timeout:g} s")
        answer = future.result()
        return bool(answer.success), str(answer.message)

    def status(self) -> TrackerStatus:
        """Return the tracker's next diagnostics (once a second) with its newest tracks."""
        self.latest = None
        if not self.spin_until(lambda: self.latest is not None):
            raise TimeoutError(f"no diagnostics from {NODE_NAME} in {self.timeout:g} s: is the tracker running on "
                               "this ROS_DOMAIN_ID?")
        self.spin_until(lambda: self.tracks is not None, timeout=min(self.timeout, 1.0))
        assert self.latest is not None
        status = self.latest
        if self.tracks is not None:
            status.tracks = [STATES.get(int(s), str(s)) for s in self.tracks.get("state", [])]
            status.detections = int(self.tracks.get("detections", -1))
        return status

    def close(self) -> None:
        """Shut the client's node and rclpy context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> TrackerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
