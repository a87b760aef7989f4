"""Run ROS 2 nodes until Ctrl-C or shutdown, then clean up: the tail of every node process."""
from __future__ import annotations

from typing import Sequence

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXECUTORS = ("single", "events")


def make_executor(kind: str = "single") -> Executor:
    """One executor for every node of the process: ``single`` (rclpy's) or ``events`` (C++, faster)."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor '{kind}' (known: {', '.join(EXECUTORS)})")


def spin_nodes(nodes: Sequence[Node], executor: Executor | None = None) -> int:
    """Spin ``nodes`` on one executor (default single-threaded) until interrupted; returns exit status 0."""
    executor = executor or SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
