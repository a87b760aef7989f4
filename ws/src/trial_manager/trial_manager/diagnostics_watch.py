"""The latest warning on ``/diagnostics`` (the tracker's camera going silent, say), to name in an abort."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from flocking_ros.adapter import QUIET_SUB, RELIABLE


class DiagnosticsWatch:
    """Keep ``warning``: "name: message" of the latest status at WARN or worse, cleared when that name is OK again."""

    def __init__(self, node: Node) -> None:
        self.warning = ""
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, RELIABLE,
                                 event_callbacks=QUIET_SUB)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            if level >= 1:
                self.warning = f"{status.name}: {status.message}"
            elif status.name and self.warning.startswith(f"{status.name}:"):
                self.warning = ""
