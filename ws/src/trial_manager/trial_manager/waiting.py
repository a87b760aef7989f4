"""Waiting inside a node's async callbacks on the steady (wall) clock, never on ``/clock``.

The trial manager follows simulated time (``use_sim_time``), which stands still while it waits for
the simulator; discovery, the watchdog and the recorder's drain are measured in wall seconds.
Long work (planning a drive) runs in a worker thread (``in_thread``) that a callback awaits
(``SteadyWait.result``) or polls, so that no callback blocks the executor for it.
"""
from __future__ import annotations

import concurrent.futures
import threading
import time
from typing import Any, Callable, TypeVar

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.timer import Timer

T = TypeVar("T")
POLL = 0.02  # s (wall) between two looks at a worker thread's result


def in_thread(function: Callable[..., T], *args: Any) -> concurrent.futures.Future[T]:
    """Start ``function(*args)`` in a daemon thread; its result (or exception) in the returned future.

    Python code in the thread shares the GIL with the executor (which gets it back every few ms); a numba
    kernel it calls must be ``nogil`` and compiled already, or it holds the executor for its whole run.
    """
    future: concurrent.futures.Future[T] = concurrent.futures.Future()

    def run() -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(function(*args))
        except BaseException as error:  # handed to whoever awaits the future
            future.set_exception(error)

    threading.Thread(target=run, name=getattr(function, "__name__", "worker"), daemon=True).start()
    return future


class SteadyWait:
    """Timers and waits of ``node`` on a steady clock (wall seconds)."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.clock = Clock(clock_type=ClockType.STEADY_TIME)
        # Its own group: a wait inside a callback of the (mutually exclusive) default group must still fire.
        self.group = ReentrantCallbackGroup()

    def timer(self, period: float, callback: Callable[[], None]) -> Timer:
        """Make a timer calling ``callback`` every ``period`` wall seconds (the node's destroy_timer ends it)."""
        return self.node.create_timer(period, callback, clock=self.clock, callback_group=self.group)

    async def sleep(self, seconds: float) -> None:
        """Yield to the executor for ``seconds`` wall seconds."""
        future = Future()
        timer = self.timer(seconds, lambda: future.done() or future.set_result(None))
        try:
            await future
        finally:
            self.node.destroy_timer(timer)

    async def result(self, future: concurrent.futures.Future[T]) -> T:
        """Yield to the executor until a worker thread's ``future`` is done; its result (or its exception)."""
        while not future.done():
            await self.sleep(POLL)
        return future.result()

    async def service_ready(self, client: Any, timeout: float = 10.0) -> bool:
        """Whether a service answers, waiting up to ``timeout`` wall seconds for discovery."""
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return False
            await self.sleep(0.05)
        return True

    async def call(self, clients: list[Any], request: Any, timeout: float = 3.0, attempts: int = 3) -> list[Any]:
        """Send ``request`` to every service client at once and return their answers, in order.

        A request unanswered after ``timeout`` wall s is sent again: a server that died and came back
        (a restarted node, before DDS has dropped the dead one) may never answer the first one;
        nothing here waits forever. Raises TimeoutError naming the first service that left
        ``attempts`` requests unanswered.
        """
        answers: list[Any] = [None] * len(clients)
        waiting = list(range(len(clients)))
        for _ in range(attempts):
            futures = {i: clients[i].call_async(request) for i in waiting}
            deadline = time.monotonic() + timeout
            while not all(f.done() for f in futures.values()) and time.monotonic() < deadline:
                await self.sleep(0.01)
            for i, future in futures.items():
                if future.done():
                    answers[i] = future.result()
                else:
                    clients[i].remove_pending_request(future)
            waiting = [i for i in waiting if not futures[i].done()]
            if not waiting:
                return answers
        raise TimeoutError(f"{clients[waiting[0]].srv_name} did not answer {attempts} requests of {timeout:g} s each")
