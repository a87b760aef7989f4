"""Record one trial as a rosbag2 bag in MCAP storage, from raw CDR messages; bags that survive a crash.

Topics: ``/sim/poses`` (geometry_msgs/PoseArray), ``/robot_<k>/cmd_wheels`` (WheelSpeeds),
``/trial/failures`` (FailureEvent), ``/trial/status`` (TrialStatus) and ``/trial/result``
(std_msgs/String: the result as JSON, written once at the end: ``finish``, or ``abort`` with the reason).
Messages are stored as received (serialized bytes, no decoding); log times are the trial manager's receive
times (ns, system clock). A bag is a folder ``<record_dir>/<label>_<time>/`` with ``metadata.yaml`` and one
``.mcap`` file, which ``ros2 bag``, ``rosbags`` and plain MCAP readers open.
While a trial runs the bag is flushed at least every ``FLUSH_PERIOD`` wall seconds (``trial_manager.bag``):
a trial manager killed mid-trial leaves a bag readable, by a streaming MCAP reader, up to its last flush;
``recover_bags`` (from ``trial_manager.bag``), called at the next start-up, makes such bags complete again.
"""
from __future__ import annotations

import json
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

from geometry_msgs.msg import PoseArray
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.timer import Timer
from std_msgs.msg import String

from flocking_interfaces.msg import FailureEvent, TrialStatus, WheelSpeeds
from flocking_ros.adapter import QUIET_SUB, RECORDER

from .bag import BagWriter, recover_bags, typestore

__all__ = ["FLUSH_PERIOD", "TrialRecorder", "recover_bags", "typestore"]

FLUSH_PERIOD = 0.5  # s (wall): the longest a received message waits before it is in the file


class TrialRecorder:
    """Raw subscriptions to a trial's topics on ``node`` and the bag being written, if any.

    The subscriptions are made once, so they are matched before a trial starts; ``start`` a bag, then
    ``finish`` it (a trial with a result), ``abort`` it (a trial that ended on an error, with the reason)
    or ``close`` it (no result). While a bag is open a steady-clock timer flushes it every ``FLUSH_PERIOD``.
    """

    def __init__(self, node: Node, robots: int, taps: bool = True) -> None:
        self.node = node
        self.topics = [("/sim/poses", PoseArray, "geometry_msgs/msg/PoseArray"),
                       ("/trial/failures", FailureEvent, "flocking_interfaces/msg/FailureEvent"),
                       ("/trial/status", TrialStatus, "flocking_interfaces/msg/TrialStatus")]
        self.topics += [(f"/robot_{k}/cmd_wheels", WheelSpeeds, "flocking_interfaces/msg/WheelSpeeds")
                        for k in range(robots)]
        self.writer: BagWriter | None = None
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.path: Path | None = None
        self.lock = threading.Lock()  # the taps and the flush timer, should an executor run them at once
        self.flushed = 0.0  # time.monotonic() of the last flush
        self.flush_timer: Timer | None = None
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.group = ReentrantCallbackGroup()
        for topic, msg_type, _ in self.topics if taps else ():
            node.create_subscription(msg_type, topic, self._tap(topic), RECORDER, raw=True, event_callbacks=QUIET_SUB)

    def start(self, record_dir: Path, label: str) -> None:
        """Open a new bag ``<record_dir>/<label>_<date>_<time>/``."""
        self.close()
        record_dir.mkdir(parents=True, exist_ok=True)
        self.path = record_dir / f"{label}_{datetime.now().strftime('%Y%m%d_%H%M%S_%f')}"
        store = typestore()
        writer = BagWriter(self.path)
        writer.open()
        self.connections = {topic: writer.add_connection(topic, name, typestore=store)
                            for topic, _, name in self.topics}
        self.connections["/trial/result"] = writer.add_connection("/trial/result", "std_msgs/msg/String",
                                                                  typestore=store)
        self.counts = dict.fromkeys(self.connections, 0)
        writer.flush()  # the header is in the file from the start
        self.flushed = time.monotonic()
        self.writer = writer
        self.flush_timer = self.node.create_timer(FLUSH_PERIOD / 2, self._flush_due, callback_group=self.group,
                                                  clock=self.steady)

    @property
    def recording(self) -> bool:
        """Whether a bag is open."""
        return self.writer is not None

    def _tap(self, topic: str) -> Callable[[bytes], None]:
        """Return the raw-subscription callback of ``topic``."""
        return lambda data: self._write(topic, data)

    def _write(self, topic: str, data: bytes) -> None:
        """Store one serialized message, logged at the receive time (ns, system clock)."""
        with self.lock:
            if self.writer is not None:
                self.writer.write(self.connections[topic], time.time_ns(), data)
                self.counts[topic] += 1
        self._flush_due()

    def _flush_due(self) -> None:
        """Flush the open bag if its last flush is ``FLUSH_PERIOD`` old."""
        with self.lock:
            now = time.monotonic()
            if self.writer is not None and now - self.flushed >= FLUSH_PERIOD:
                self.writer.flush()
                self.flushed = now

    def finish(self, summary: dict) -> str:
        """Write the result, close the bag and return its folder ('' when none was open)."""
        if self.writer is None:
            return ""
        self._write("/trial/result", serialize_message(String(data=json.dumps(summary))))
        path = str(self.path)
        self.close()
        return path

    def abort(self, summary: dict) -> str:
        """Close the bag of a trial that did not end normally, ``summary`` (with its reason) as the result.

        ``summary`` gets ``aborted: True`` and ``completed: False`` unless it says otherwise; returns the
        bag's folder ('' when none was open).
        """
        return self.finish({"aborted": True, "completed": False, **summary})

    def close(self) -> None:
        """Close the open bag, if any, without a result."""
        with self.lock:
            writer, self.writer = self.writer, None
        if self.flush_timer is not None:
            self.node.destroy_timer(self.flush_timer)
            self.flush_timer = None
        if writer is not None:
            writer.close()
