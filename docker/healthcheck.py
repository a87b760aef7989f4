"""The image's HEALTHCHECK: exit 0 when this container's role is healthy, 1 (with the reason) otherwise.

Standard library only and no ROS start-up, so a check costs a few milliseconds of CPU. The role is the one
``flock_testbeds.containers.role`` wrote to ``/tmp/flock_role`` before it started the node:
- ``discovery``: the discovery server's UDP port (``/tmp/flock_port``) is bound;
- a node role: ``FLOCK_HEALTH_FILE`` (``flocking_ros.health``) was rewritten in the last ``STALE_S`` s, and at
  least one of its publishers has a matched subscriber (the node is in the graph and heard);
- ``trial`` and other commands: always healthy while they run.
"""
from __future__ import annotations

import json
import os
import sys
import time

STALE_S = 10.0  # s: the node rewrites the file every 2 s


def port_bound(port: int) -> bool:
    """Return True when a UDP socket of this network namespace is bound to ``port``."""
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table, encoding="ascii") as rows:
                next(rows)
                if any(int(row.split()[1].rsplit(":", 1)[1], 16) == port for row in rows):
                    return True
        except (OSError, StopIteration, ValueError, IndexError):
            continue
    return False


def check(role: str) -> str:
    """Return '' when ``role`` is healthy, else why not."""
    if role == "discovery":
        with open("/tmp/flock_port", encoding="ascii") as text:
            port = int(text.read())
        return "" if port_bound(port) else f"discovery server: UDP port {port} not bound"
    if role not in ("robot", "sim", "camera", "tracker", "manager", "view"):
        return ""
    path = os.environ.get("FLOCK_HEALTH_FILE", "/tmp/flock_health.json")
    with open(path, encoding="utf-8") as text:
        health = json.load(text)
    age = time.time() - float(health["time"])
    if age > STALE_S:
        return f"{role}: {path} is {age:.0f} s old (the node's executor stopped)"
    if int(health["matched"]) < 1:
        return f"{role}: none of its {health['publishers']} publishers has a subscriber (not in the graph yet)"
    return ""


def main() -> int:
    """Check the role written at start-up; print the reason and return 1 when unhealthy."""
    try:
        with open("/tmp/flock_role", encoding="ascii") as text:
            problem = check(text.read().strip())
    except (OSError, ValueError, KeyError) as error:
        problem = f"no health evidence yet: {error}"
    if problem:
        print(problem)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
