"""Record one trial as a rosbag2 bag in MCAP storage (``rosbags`` writer), from raw CDR messages.

Topics: ``/sim/poses`` (geometry_msgs/PoseArray), ``/robot_<k>/cmd_wheels`` (WheelSpeeds),
``/trial/failures`` (FailureEvent), ``/trial/status`` (TrialStatus) and ``/trial/result``
(std_msgs/String: the result as JSON, written once at the end). Messages are stored as received
(serialized bytes, no decoding); log times are the trial manager's receive times (ns, system clock).
A bag is a folder ``<record_dir>/<label>_<time>/`` with ``metadata.yaml`` and one ``.mcap`` file, which
``ros2 bag``, ``rosbags`` and plain MCAP readers open.
"""
from __future__ import annotations

import json
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PoseArray
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from std_msgs.msg import String

from flocking_interfaces.msg import FailureEvent, TrialStatus, WheelSpeeds
from flocking_ros.adapter import QUIET_SUB, RECORDER

_TYPESTORE: Any = None


def typestore() -> Any:
    """Return the Jazzy type store plus this project's messages (parsed from the installed .msg files)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        store = get_typestore(Stores.ROS2_JAZZY)
        share = Path(get_package_share_directory("flocking_interfaces")) / "msg"
        types = {}
        for path in sorted(share.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"flocking_interfaces/msg/{path.stem}"))
        store.register(types)
        _TYPESTORE = store
    return _TYPESTORE


class TrialRecorder:
    """Raw subscriptions to a trial's topics on ``node`` and the bag being written, if any.

    The subscriptions are made once, so they are matched before a trial starts; ``start`` a bag,
    ``finish`` it.
    """

    def __init__(self, node: Node, robots: int, taps: bool = True) -> None:
        self.node = node
        self.topics = [("/sim/poses", PoseArray, "geometry_msgs/msg/PoseArray"),
                       ("/trial/failures", FailureEvent, "flocking_interfaces/msg/FailureEvent"),
                       ("/trial/status", TrialStatus, "flocking_interfaces/msg/TrialStatus")]
        self.topics += [(f"/robot_{k}/cmd_wheels", WheelSpeeds, "flocking_interfaces/msg/WheelSpeeds")
                        for k in range(robots)]
        self.writer: Writer | None = None
        self.connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.path: Path | None = None
        for topic, msg_type, _ in self.topics if taps else ():
            node.create_subscription(msg_type, topic, self._tap(topic), RECORDER, raw=True, event_callbacks=QUIET_SUB)

    def start(self, record_dir: Path, label: str) -> None:
        """Open a new bag ``<record_dir>/<label>_<date>_<time>/``."""
        self.close()
        record_dir.mkdir(parents=True, exist_ok=True)
        self.path = record_dir / f"{label}_{datetime.now().strftime('%Y%m%d_%H%M%S_%f')}"
        store = typestore()
        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self.connections = {topic: writer.add_connection(topic, name, typestore=store)
                            for topic, _, name in self.topics}
        self.connections["/trial/result"] = writer.add_connection("/trial/result", "std_msgs/msg/String",
                                                                  typestore=store)
        self.counts = dict.fromkeys(self.connections, 0)
        self.writer = writer

    @property
    def recording(self) -> bool:
        """Whether a bag is open."""
        return self.writer is not None

    def _tap(self, topic: str) -> Callable[[bytes], None]:
        """Return the raw-subscription callback of ``topic``."""
        return lambda data: self._write(topic, data)

    def _write(self, topic: str, data: bytes) -> None:
        """Store one serialized message, logged at the receive time (ns, system clock)."""
        if self.writer is not None:
            self.writer.write(self.connections[topic], time.time_ns(), data)
            self.counts[topic] += 1

    def finish(self, summary: dict) -> str:
        """Write the result, close the bag and return its folder ('' when none was open)."""
        if self.writer is None:
            return ""
        self._write("/trial/result", serialize_message(String(data=json.dumps(summary))))
        path = str(self.path)
        self.close()
        return path

    def close(self) -> None:
        """Close the open bag, if any, without a result."""
        if self.writer is not None:
            writer, self.writer = self.writer, None
            writer.close()
