"""Run LD nodes until SIGINT, SIGTERM or SIGHUP, then stop every robot's base before exiting.

rclpy's own signal handling would shut the context down first, after which nothing can be
published; so rclpy is initialised without it (``SignalHandlerOptions.NO``) and Python handlers only
note the signal. The executor spins in the main thread, one ready callback at a time and without a
timeout (rclpy makes a timer for every timed wait, a cost on each of the many waits of a cycle; the
events executor waits at most ``flocking_ros.spin.EVENTS_WAIT``);
the safety timer (every ``WATCH_PERIOD`` s) wakes it, so a signal is seen within that period; then
every node commands zero (``stop``), the commands get up to ``FLUSH_TIME`` seconds in all to be
acknowledged, and the process exits with status 0.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from types import FrameType
from typing import Any, Callable, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from flocking_ros.adapter import FAILURE_EVENTS, FLEET_COMMAND, QUIET_SUB
from flocking_ros.health import health_from_env
from flocking_ros.security import refuse_security
from flocking_ros.spin import add_nodes, make_executor, prime_log_callers, report_callbacks, spin_once
from flocking_ros.trial_tag import TRIAL_CURRENT

from .safety import WATCH_PERIOD

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
FLUSH_TIME = 0.2  # s: at most this long for the zero commands to be acknowledged, in all


class StopSignals:
    """Note SIGINT, SIGTERM and SIGHUP (the first one's name in ``received``) instead of dying of them."""

    def __init__(self) -> None:
        self.received = ""
        self._saved: dict[int, Any] = {}

    def install(self) -> None:
        """Install the handlers (from the main thread), remembering the previous ones."""
        for signum in STOP_SIGNALS:
            self._saved[signum] = signal.signal(signum, self._note)

    def restore(self) -> None:
        """Put the previous handlers back."""
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)
        self._saved.clear()

    def _note(self, signum: int, frame: FrameType | None) -> None:
        self.received = self.received or signal.Signals(signum).name


def parse_ids(options: argparse.Namespace) -> list[int]:
    """Return the robot ids named by --robot, --ids or --robots/--first; ValueError naming what is wrong."""
    if options.robot is not None:
        ids = [options.robot]
    elif options.ids:
        try:
            ids = [int(k) for k in options.ids.split(",")]
        except ValueError:
            raise ValueError(f"--ids expects comma-separated integers, got '{options.ids}'") from None
    else:
        ids = list(range(options.first, options.first + (options.robots or 1)))
    if any(k < 0 for k in ids):
        raise ValueError("robot ids must be non-negative")
    return ids


def run_robots(program: str, ids: Sequence[int], make_node: Callable[[int], Any], executor: str = "single",
               args: list[str] | None = None) -> int:
    """Make the node of each robot in ``ids`` with ``make_node`` and spin them until a stop signal.

    A ValueError, OSError or refused parameter while making a node is printed as one line
    ``<program>: error: ...`` and gives exit status 2, as does ``ROS_SECURITY_ENABLE=true`` with a Fast DDS
    built without DDS Security; otherwise the exit status is 0.
    """
    refuse_security(program)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signals = StopSignals()
    signals.install()
    nodes: list[Any] = []
    try:
        try:
            for k in ids:
                nodes.append(make_node(k))
        except (ValueError, OSError, ParameterException) as error:  # a bad controller, model or parameter
            print(f"{program}: error: {error}", file=sys.stderr)
            return 2
        share_watch(nodes)
        spinner = make_executor(executor)
        add_nodes(spinner, nodes)
        prime_log_callers()
        health_from_env(nodes)  # a container's healthcheck evidence (FLOCK_HEALTH_FILE)
        try:
            while not signals.received and rclpy.ok():
                spin_once(spinner)  # the safety timer wakes it at least every WATCH_PERIOD s
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        why = f"stopped by {signals.received}" if signals.received else "shutting down"
        stop_nodes(nodes, why)
        report_callbacks()
        return 0
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        signals.restore()


# What every LD node subscribes to alike: sim time (rclpy's TimeSource), the trial, fleet commands, failures.
SHARED_TOPICS = ("/clock", TRIAL_CURRENT, FLEET_COMMAND, FAILURE_EVENTS)


def share_watch(nodes: Sequence[Any]) -> None:
    """Give the nodes of one process one safety timer and one subscription to each shared topic instead of one each.

    Every entity costs each of the executor's many waits a cycle (about 1 us in rclpy's Python).
    """
    if len(nodes) < 2:
        return
    share_subscriptions(nodes)
    for node in nodes:
        node.destroy_timer(node.safety.timer)

    def watch_all() -> None:
        for node in nodes:
            node.safety.watch()

    steady = Clock(clock_type=ClockType.STEADY_TIME)
    nodes[0].safety.timer = nodes[0].create_timer(WATCH_PERIOD, watch_all, clock=steady)


def stop_nodes(nodes: Sequence[Any], why: str) -> None:
    """Command zero on every node's base, then give the commands up to FLUSH_TIME s in all to go out."""
    if not rclpy.ok():
        return
    for node in nodes:
        node.safety.stop(why)
    deadline = time.monotonic() + FLUSH_TIME
    for node in nodes:
        node.base.flush(deadline - time.monotonic())


def share_subscriptions(nodes: Sequence[Any], topics: Sequence[str] = SHARED_TOPICS) -> None:
    """Replace the nodes' own subscriptions to each of ``topics`` by one on the first node that calls them all.

    The same callbacks, in node order, for each message: one executor entity and one dispatch per topic
    for the process instead of one per node (ten ``/clock`` subscriptions made each ``/clock`` ten callbacks).
    """
    for topic in topics:
        subscriptions = [(node, s) for node in nodes for s in node.subscriptions if s.topic_name == topic]
        if len(subscriptions) < 2:
            continue
        first = subscriptions[0][1]
        callbacks = [s.callback for _, s in subscriptions]
        for node, subscription in subscriptions:
            node.destroy_subscription(subscription)

        def fan_out(msg: Any, callbacks: list[Callable[[Any], None]] = callbacks) -> None:
            for callback in callbacks:
                callback(msg)

        nodes[0].create_subscription(first.msg_type, topic, fan_out, first.qos_profile, event_callbacks=QUIET_SUB)
