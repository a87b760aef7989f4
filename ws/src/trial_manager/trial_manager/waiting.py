"""Waiting inside a node's async callbacks on the steady (wall) clock, never on ``/clock``.

The trial manager follows simulated time (``use_sim_time``), which stands still while it waits for
the simulator; discovery, the watchdog and the recorder's drain are measured in wall seconds.
"""
from __future__ import annotations

import time
from typing import Any, Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.timer import Timer


class SteadyWait:
    """Timers and waits of ``node`` on a steady clock (wall seconds)."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.clock = Clock(clock_type=ClockType.STEADY_TIME)

    def timer(self, period: float, callback: Callable[[], None]) -> Timer:
        """Make a timer calling ``callback`` every ``period`` wall seconds (the node's destroy_timer ends it)."""
        return self.node.create_timer(period, callback, clock=self.clock)

    async def sleep(self, seconds: float) -> None:
        """Yield to the executor for ``seconds`` wall seconds."""
        future = Future()
        timer = self.timer(seconds, lambda: future.done() or future.set_result(None))
        try:
            await future
        finally:
            self.node.destroy_timer(timer)

    async def service_ready(self, client: Any, timeout: float = 10.0) -> bool:
        """Whether a service answers, waiting up to ``timeout`` wall seconds for discovery."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return False
            await self.sleep(0.05)
        return True
