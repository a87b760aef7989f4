"""Run ROS 2 nodes until Ctrl-C or shutdown, then clean up: the tail of every node process."""
from __future__ import annotations

import inspect
import sys
from typing import Any, Callable, Sequence, cast

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from flocking_ros.budget import TimedExecutor, budget_from_env, process_times, time_callbacks
from flocking_ros.health import health_from_env
from flocking_ros.security import refuse_security

EXECUTORS = ("single", "events")
RCLPY_TOPICS = ("/parameter_events", "/clock")  # what rclpy itself writes (every node) and reads (use_sim_time)
# s: the longest one wait of the events executor. rclpy 7.1's EventsExecutor (C++) takes nothing from another
# process when it waits without a timeout: ``spin()`` and ``spin_once()`` loop on one core while requests,
# messages and signals go unanswered (an LD node's get_parameters "did not answer 3 requests of 3 s each");
# with a timeout it answers within a millisecond. So it is only ever spun with one.
EVENTS_WAIT = 0.1


def is_events(executor: Any) -> bool:
    """Whether ``executor`` is rclpy's EventsExecutor (a C++ class, not an ``rclpy.executors.Executor``)."""
    return not isinstance(executor, Executor)


def spin_once(executor: Executor) -> None:
    """Run one ready callback, waiting for one without a timeout (the events executor: at most EVENTS_WAIT s).

    rclpy's own executors make a timer for every timed wait, a cost on each of the many waits of a cycle.
    """
    if is_events(executor):
        executor.spin_once(timeout_sec=EVENTS_WAIT)
    else:
        executor.spin_once()


def make_executor(kind: str = "single") -> Executor:
    """One executor for every node of the process: ``single`` (rclpy's) or ``events`` (C++, faster).

    With ``FLOCK_CALLBACK_BUDGET`` set (``flocking_ros.budget``) ``single`` is a ``TimedExecutor``.
    """
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        budget = budget_from_env()
        return TimedExecutor(budget) if budget else SingleThreadedExecutor()
    raise ValueError(f"unknown executor '{kind}' (known: {', '.join(EXECUTORS)})")


def drop_default_event_handlers(node: Node) -> None:
    """Destroy the QoS event handlers rclpy gives its own ``/parameter_events`` writer and ``/clock`` reader.

    They only log (an incompatible QoS), and each is a Python waitable that rclpy's executor rebuilds and
    checks on every wait, about twice the cost of a subscription: four of them per node.
    """
    entities: list[Any] = [*node.publishers, *node.subscriptions]
    for entity in entities:
        if entity.topic_name not in RCLPY_TOPICS:
            continue
        handlers = cast(list, entity.event_handlers)
        for handler in handlers:
            node.remove_waitable(handler)
            handler.destroy()
        handlers.clear()


def add_nodes(executor: Executor, nodes: Sequence[Node]) -> None:
    """Add ``nodes`` to ``executor`` (without rclpy's default event handlers); with a callback budget, time them."""
    for node in nodes:
        drop_default_event_handlers(node)
        executor.add_node(node)
    budget = budget_from_env()
    if budget and not isinstance(executor, TimedExecutor):
        time_callbacks(nodes, process_times(budget))


def report_callbacks() -> None:
    """With a callback budget: log the process's longest callback (call it once, at exit)."""
    budget = budget_from_env()
    if budget:
        process_times(budget).report()


def prime_log_callers() -> None:
    """Resolve the files of the loaded modules now, as rclpy's first log line would in a callback.

    rclpy names a log call's caller with ``inspect.getframeinfo``; its first call makes ``inspect`` resolve
    the real path of every loaded module's file (0.1-0.2 s of a busy machine). Call it before spinning.
    """
    frame = inspect.currentframe()
    if frame is not None:
        inspect.getframeinfo(frame)


def spin_nodes(nodes: Sequence[Node], executor: Executor | None = None) -> int:
    """Spin ``nodes`` on one executor (default single-threaded) until interrupted; returns exit status 0."""
    executor = executor or make_executor()
    add_nodes(executor, nodes)
    prime_log_callers()
    health_from_env(nodes)  # a container's healthcheck evidence (FLOCK_HEALTH_FILE)
    try:
        if is_events(executor):
            while rclpy.ok():
                spin_once(executor)
        else:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rclpy's RCLError "context is not valid": a signal shut the context down mid-wait
        if rclpy.ok():
            raise
    finally:
        report_callbacks()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_node(program: str, make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Run one node process: ``rclpy.init``, ``make_node()``, spin until shutdown; returns the exit status.

    A ValueError or OSError while making the node (a bad parameter, world, model or calibration file)
    is printed as one line ``<program>: error: ...`` and gives exit status 2, and so does
    ``ROS_SECURITY_ENABLE=true`` (``flocking_ros.security``: these wheels have no DDS Security).
    """
    refuse_security(program)
    rclpy.init(args=args)
    try:
        node = make_node()
    except (ValueError, OSError) as error:
        print(f"{program}: error: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    return spin_nodes([node])
