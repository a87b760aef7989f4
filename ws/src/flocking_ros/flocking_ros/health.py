"""A container healthcheck's evidence: a small JSON file that the node process rewrites every few seconds.

With ``FLOCK_HEALTH_FILE`` set (the container image sets it), ``HealthFile`` adds one wall-clock timer to the
process's first node. Every ``period`` s it writes, atomically, the wall time, the process's node names and how
many of their publishers have a matched subscriber (the node is in the graph and someone hears it). The
healthcheck (``docker/healthcheck.py``) reads it without starting ROS: a process whose executor has stopped
leaves the file to go stale.
"""
from __future__ import annotations

import json
import os
import time
from typing import Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

HEALTH_ENV = "FLOCK_HEALTH_FILE"
HEALTH_PERIOD_S = 2.0  # wall s between two writes


class HealthFile:
    """Rewrite ``path`` every ``period`` wall seconds with the liveness and graph matching of ``nodes``."""

    def __init__(self, nodes: Sequence[Node], path: str, period: float = HEALTH_PERIOD_S) -> None:
        self.nodes, self.path = list(nodes), path
        self.timer = self.nodes[0].create_timer(period, self.write, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.write()

    def snapshot(self) -> dict[str, object]:
        """Return the file's content: wall time (s), node names, publishers and matched publishers."""
        publishers = [pub for node in self.nodes for pub in node.publishers
                      if not pub.topic_name.endswith(("/rosout", "/parameter_events"))]
        matched = sum(1 for pub in publishers if pub.get_subscription_count() > 0)
        return {"time": time.time(), "pid": os.getpid(), "nodes": [n.get_fully_qualified_name() for n in self.nodes],
                "publishers": len(publishers), "matched": matched}

    def write(self) -> None:
        """Write the snapshot atomically (a reader never sees half a file); an OSError is ignored."""
        partial = f"{self.path}.{os.getpid()}"
        try:
            with open(partial, "w", encoding="utf-8") as out:
                json.dump(self.snapshot(), out)
            os.replace(partial, self.path)
        except OSError:
            pass


def health_from_env(nodes: Sequence[Node]) -> HealthFile | None:
    """Start a ``HealthFile`` for ``nodes`` when ``FLOCK_HEALTH_FILE`` names a path; None otherwise."""
    path = os.environ.get(HEALTH_ENV, "")
    return HealthFile(nodes, path) if path and nodes else None
