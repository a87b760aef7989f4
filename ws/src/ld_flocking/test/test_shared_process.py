"""LD nodes sharing one process: one subscription per shared topic, and the events executor.

``share_watch`` leaves one ``/clock``, ``/trial/current``, ``/fleet/command`` and ``/trial/failures``
subscription for the process, calling every node's own callback (in-process, real nodes and a real
publisher in the same context). ``ld_node --executor events`` (a real process) answers parameter
requests and stops on SIGINT: rclpy's EventsExecutor spun without a timeout answered nothing from another
process. Isolated ROS environment (``ros_env_factory``); every wait is bounded, none is a sleep.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from typing import Any, Callable, ContextManager, Iterator

import pytest

WAIT_S = 20.0  # s: bound of every wait (a cold, busy machine)


@pytest.fixture()
def context(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(124):
        ctx = Context()
        rclpy.init(context=ctx)
        yield ctx
        rclpy.try_shutdown(context=ctx)


def _spin_until(executor: Any, done: Callable[[], bool]) -> bool:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline and not done():
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_shared_topics_have_one_subscription_that_reaches_every_node(context: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock as ClockMsg

    from flocking_interfaces.msg import FailureEvent
    from flocking_ros.adapter import FAILURE_EVENTS, RELIABLE
    from ld_flocking.node import LDNode
    from ld_flocking.run import SHARED_TOPICS, share_watch

    overrides = [Parameter("use_sim_time", value=True)]
    nodes = [LDNode(k, report_qos=False, context=context, parameter_overrides=overrides) for k in range(3)]
    source = Node("shared_topics_source", context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        share_watch(nodes)
        for topic in SHARED_TOPICS:
            assert [n.robot_id for n in nodes for s in n.subscriptions if s.topic_name == topic] == [0], topic
        for node in nodes:
            executor.add_node(node)
        executor.add_node(source)
        clock = source.create_publisher(ClockMsg, "/clock", 10)
        failures = source.create_publisher(FailureEvent, FAILURE_EVENTS, RELIABLE)
        assert _spin_until(executor, lambda: clock.get_subscription_count() > 0
                           and failures.get_subscription_count() > 0), "no discovery"
        msg = ClockMsg()
        msg.clock.sec = 123
        clock.publish(msg)
        assert _spin_until(executor, lambda: all(n.get_clock().now().nanoseconds == 123 * 10**9 for n in nodes))
        failures.publish(FailureEvent(robot_id=2, trial=0, cause="test"))
        assert _spin_until(executor, lambda: nodes[2].failed)
        assert not nodes[0].failed and not nodes[1].failed
    finally:
        executor.shutdown()
        source.destroy_node()
        for node in nodes:
            node.destroy_node()


def test_events_executor_answers_parameter_requests_and_stops_on_sigint(context: Any) -> None:
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    process = subprocess.Popen([sys.executable, "-m", "ld_flocking.node", "--ids", "0,1", "--executor", "events"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client_node = Node("events_executor_client", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client_node)
    try:
        for robot in (0, 1):
            client = client_node.create_client(GetParameters, f"/robot_{robot}/ld_node/get_parameters")
            assert client.wait_for_service(timeout_sec=WAIT_S), f"robot {robot}: no parameter service"
            future = client.call_async(GetParameters.Request(names=["robot_id"]))
            assert _spin_until(executor, future.done), f"robot {robot}: get_parameters unanswered"
            assert future.result().values[0].integer_value == robot
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=WAIT_S) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        executor.shutdown()
        client_node.destroy_node()
