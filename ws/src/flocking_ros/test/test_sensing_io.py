"""The sensing publisher: per-robot messages from poses, matching the core emulation."""
from __future__ import annotations

import functools
import math
from typing import Any, Callable, ContextManager, Iterator

import numpy as np
import pytest


@pytest.fixture()
def node(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    with ros_env_factory(86):
        ctx = Context()
        rclpy.init(context=ctx)
        host = Node("sensing_test", context=ctx)
        yield host
        host.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_one_cycle_matches_the_core_emulation(node: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from flocking_core.ld.robot import load_robot
    from flocking_core.world.sensing import SENSOR_RANGE, emulate_range_bearing
    from flocking_ros.adapter import stamp_ns
    from flocking_ros.sensing_io import SensingPublisher

    robot = load_robot("moorebot")
    sensing = SensingPublisher(node, 3, robot)
    sent: dict[str, Any] = {}
    for pubs in (sensing.rb_pubs, sensing.goal_pubs, sensing.ir_pubs, sensing.odom_pubs):
        for pub in pubs:
            monkeypatch.setattr(pub, "publish", functools.partial(sent.__setitem__, pub.topic_name))
    poses = np.array([[1.0, 1.0, 0.0], [1.5, 1.2, 1.0], [9.0, 9.0, -2.0]])
    ir = np.full((3, len(robot.ir_angles)), robot.ir_max_range)
    sensing.publish(poses, ir, (5.0, 5.0), 1_500_000_000, 7, 0.01, 0.02, 3, only={0, 1})
    assert len(sent) == 8 and not any(topic.startswith("/robot_2/") for topic in sent)
    expected = emulate_range_bearing(poses, SENSOR_RANGE, (5.0, 5.0), 0.01, 0.02, 3, 7)
    for k in (0, 1):
        rb = sent[f"/robot_{k}/range_bearing"]
        assert rb.header.frame_id == f"robot_{k}/base_link" and rb.cycle == 7
        assert stamp_ns(rb.header.stamp) == 1_500_000_000
        assert np.array_equal(np.asarray(rb.range), expected[k][1])
        assert np.array_equal(np.asarray(rb.bearing_x), expected[k][2])
        goal = sent[f"/robot_{k}/goal_bearing"]
        assert goal.has_vector and goal.bearing == math.atan2(expected[k][5], expected[k][4])
        odom = sent[f"/robot_{k}/odom"]
        assert odom.header.frame_id == "odom" and (odom.x, odom.y, odom.heading) == tuple(poses[k])
        assert list(sent[f"/robot_{k}/ir"].angle) == robot.ir_angle_array().tolist()
