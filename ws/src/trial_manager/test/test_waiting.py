"""Work in a worker thread awaited from a callback (``waiting.in_thread``, ``SteadyWait.result``).

The executor keeps running other callbacks while the thread works: the thread waits for an event that only a
timer callback of the same node sets, so it finishes only if the executor was not blocked. Its result, or its
exception, comes back to the awaiting coroutine. Every wait is bounded (generous deadlines, no fixed sleeps).
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, ContextManager, Iterator

import pytest

DEADLINE_S = 60.0


@pytest.fixture()
def graph(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[tuple[Any, Any]]:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    with ros_env_factory(89):
        ctx = Context()
        rclpy.init(context=ctx)
        host = Node("waiting_test", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(host)
        yield host, executor
        executor.shutdown()
        host.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _run(graph: tuple[Any, Any], work: Callable[[], Any]) -> Any:
    """Await ``work`` in a worker thread from a task of the node's executor; return what the task returned."""
    from trial_manager.waiting import SteadyWait, in_thread

    node, executor = graph
    wait = SteadyWait(node)

    async def task() -> Any:
        try:
            return ("result", await wait.result(in_thread(work)))
        except Exception as error:  # the worker's exception, as the awaiting callback sees it
            return ("error", error)

    future = executor.create_task(task)
    deadline = time.monotonic() + DEADLINE_S
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    assert future.done(), "the awaited worker never finished"
    return future.result()


def test_the_executor_runs_callbacks_while_the_worker_works(graph: tuple[Any, Any]) -> None:
    ticked = threading.Event()
    graph[0].create_timer(0.01, ticked.set)

    def work() -> str:
        ticked.clear()
        assert ticked.wait(DEADLINE_S), "no timer callback ran while the worker worked"
        return "planned"

    assert _run(graph, work) == ("result", "planned")


def test_the_workers_exception_reaches_the_awaiting_callback(graph: tuple[Any, Any]) -> None:
    def work() -> None:
        raise ValueError("no plan")

    kind, error = _run(graph, work)
    assert kind == "error" and isinstance(error, ValueError) and str(error) == "no plan"
