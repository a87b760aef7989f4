"""The lab view node in process: /tf of the seen robots, /lab/markers of the arena and the robots, bad input.

A test node publishes a PoseArray of 3 robots with robot 1 not seen (NaN row) and a failure of
robot 2, then checks the transforms ``world`` -> ``robot_k/base_link`` (m, rad as quaternion about
z), the robots' layer (disc per robot, X on the failed one, labels), the static layer latched for a
subscriber that comes late, and that refused input (wrong length, unknown robot, bad JSON) changes
nothing and the node goes on. Every wait is bounded.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, ContextManager, Iterator

import numpy as np
import pytest

ROBOTS = 3
WAIT_S = 10.0  # bounded wait for any expected message
POSES = np.array([[1.0, 2.0, 0.5], [np.nan, np.nan, np.nan], [3.0, 1.5, -1.0]])

pytestmark = pytest.mark.timeout(120)


class Rig:
    """The view node and a test node with the view's inputs (publishers) and outputs (subscribers)."""

    def __init__(self, ctx: Any) -> None:
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage
        from visualization_msgs.msg import MarkerArray

        from flocking_interfaces.msg import CycleGo, FailureEvent
        from flocking_ros.adapter import LATCHED, RELIABLE
        from lab_view.view_node import LabViewNode

        params = [Parameter("world", value="obs1"), Parameter("robots", value=ROBOTS), Parameter("rate", value=20.0)]
        self.view = LabViewNode(context=ctx, parameter_overrides=params)
        self.host = Node("lab_view_test", context=ctx)
        self.poses_pub = self.host.create_publisher(PoseArray, "/robot_poses", RELIABLE)
        self.failure_pub = self.host.create_publisher(FailureEvent, "/trial/failures", RELIABLE)
        self.go_pub = self.host.create_publisher(CycleGo, "/sim/go", RELIABLE)
        self.tracks_pub = self.host.create_publisher(String, "/tracker/tracks", RELIABLE)
        self.tf: list[Any] = []
        self.markers: list[Any] = []
        self.host.create_subscription(TFMessage, "/tf", self.tf.append, RELIABLE)
        self.host.create_subscription(MarkerArray, "/lab/markers", self.markers.append, LATCHED)
        self.marker_type = MarkerArray
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.view)
        self.executor.add_node(self.host)

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT_S) -> bool:
        """Spin both nodes until ``done()`` or ``timeout`` s (wall)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def send_poses(self, poses: np.ndarray, ns: int, frame: str = "world") -> None:
        """Publish ``poses`` (n, 3: x m, y m, heading rad; NaN rows allowed) in ``frame``, stamped ``ns``."""
        from geometry_msgs.msg import PoseArray

        from flocking_ros.adapter import fill_pose_array

        msg = PoseArray()
        msg.header.frame_id = frame
        fill_pose_array(msg, poses, ns)
        self.poses_pub.publish(msg)

    def close(self) -> None:
        """Destroy both nodes."""
        self.executor.shutdown()
        self.view.destroy_node()
        self.host.destroy_node()


@pytest.fixture()
def rig(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Rig]:
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(120):
        ctx = Context()
        rclpy.init(context=ctx)
        harness = Rig(ctx)
        try:
            tf_pub = harness.view.tf_pub
            assert tf_pub is not None
            assert harness.spin_until(lambda: harness.poses_pub.get_subscription_count() > 0 and
                                      harness.failure_pub.get_subscription_count() > 0 and
                                      tf_pub.get_subscription_count() > 0)
            yield harness
        finally:
            harness.close()
            rclpy.try_shutdown(context=ctx)


def _by_ns(array: Any) -> dict[tuple[str, int], Any]:
    return {(m.ns, m.id): m for m in array.markers}


def _robot_layer(rig: Rig, failed: int | None) -> dict[tuple[str, int], Any] | None:
    """Return the latest robots' layer received, if it shows robot 0 (and ``failed`` with an X)."""
    from visualization_msgs.msg import Marker

    for array in reversed(rig.markers):
        layer = _by_ns(array)
        if ("robots", 0) in layer and layer[("robots", 0)].action == Marker.ADD:
            if failed is None or layer.get(("failed", failed), Marker()).action == Marker.ADD:
                return layer
    return None


def _transforms(rig: Rig) -> dict[str, Any]:
    return {t.child_frame_id: t for msg in rig.tf for t in msg.transforms}


def test_tf_and_markers_of_seen_and_failed_robots(rig: Rig) -> None:
    from visualization_msgs.msg import Marker

    from flocking_interfaces.msg import FailureEvent
    from lab_view.state import FAILED, WORKING

    rig.failure_pub.publish(FailureEvent(robot_id=2, cause="injected"))
    assert rig.spin_until(lambda: bool(rig.view.state.failed[2]))
    rig.send_poses(POSES, 2_000_000_000)
    assert rig.spin_until(lambda: len(rig.tf) > 0 and _robot_layer(rig, failed=2) is not None)
    tf = _transforms(rig)
    assert sorted(tf) == ["robot_0/base_link", "robot_2/base_link"]  # robot 1 not seen: no transform
    for k in (0, 2):
        t = tf[f"robot_{k}/base_link"]
        assert t.header.frame_id == "world" and t.header.stamp.sec == 2
        assert (t.transform.translation.x, t.transform.translation.y) == pytest.approx(tuple(POSES[k, :2]))
        assert 2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w) == pytest.approx(POSES[k, 2])
    layer = _robot_layer(rig, failed=2)
    assert layer is not None
    radius = rig.view.radius
    disc = layer[("robots", 0)]
    assert disc.header.frame_id == "world" and disc.type == Marker.CYLINDER
    assert (disc.pose.position.x, disc.pose.position.y) == pytest.approx((1.0, 2.0))
    assert disc.scale.x == pytest.approx(2 * radius)
    assert (disc.color.r, disc.color.g, disc.color.b) == pytest.approx(WORKING[:3])
    assert layer[("robots", 1)].action == Marker.DELETE  # never seen
    assert (layer[("robots", 2)].color.r, layer[("robots", 2)].color.g) == pytest.approx(FAILED[:2])
    cross = layer[("failed", 2)]
    assert cross.type == Marker.LINE_LIST and len(cross.points) == 4
    assert layer[("failed", 0)].action == Marker.DELETE
    assert (layer[("labels", 0)].text, layer[("labels", 2)].text) == ("0", "2 failed")


def test_static_layer_is_latched_for_a_late_subscriber(rig: Rig) -> None:
    from flocking_core.world.layout import with_robot_count
    from flocking_ros.adapter import LATCHED

    world = with_robot_count("obs1", ROBOTS)
    late: list[Any] = []
    rig.spin_until(lambda: False, timeout=0.5)  # the static layer went out long before this subscriber
    rig.host.create_subscription(rig.marker_type, "/lab/markers", late.append, LATCHED)
    assert rig.spin_until(lambda: any(("arena", 0) in _by_ns(a) for a in late))
    static = next(_by_ns(a) for a in late if ("arena", 0) in _by_ns(a))
    assert {ns for ns, _ in static} == {"arena", "start_area", "goal_area", "cylinders"} | (
        {"walls"} if len(world.segments) else set())
    assert sum(ns == "cylinders" for ns, _ in static) == len(world.cylinders)
    outline = static[("arena", 0)]
    assert [(p.x, p.y) for p in outline.points][:3] == [(0.0, 0.0), (world.arena_side, 0.0),
                                                        (world.arena_side, world.arena_side)]
    goal = static[("goal_area", 0)]
    x0, y0, x1, y1 = world.goal_area
    assert (goal.pose.position.x, goal.scale.x) == pytest.approx((0.5 * (x0 + x1), x1 - x0))


def test_bad_input_is_ignored_and_a_new_trial_clears_failures(rig: Rig) -> None:
    from std_msgs.msg import String

    from flocking_interfaces.msg import CycleGo, FailureEvent

    rig.send_poses(POSES, 1_000_000_000)
    assert rig.spin_until(lambda: rig.view.state.stamp_ns == 1_000_000_000)
    rig.send_poses(POSES[:2], 1_100_000_000)  # wrong length
    rig.send_poses(POSES, 1_150_000_000, frame="map")  # not the world frame
    rig.failure_pub.publish(FailureEvent(robot_id=99, cause="random"))  # unknown robot
    rig.tracks_pub.publish(String(data="{not json"))
    rig.tracks_pub.publish(String(data='{"state": [0, 7]}'))
    rig.send_poses(np.array([[1.0, np.inf, 0.0], [0.5, 0.5, 0.0], [3.0, 1.5, -1.0]]), 1_200_000_000)  # bad row 0
    assert rig.spin_until(lambda: rig.view.state.stamp_ns == 1_200_000_000)
    state = rig.view.state
    assert state.seen.tolist() == [False, True, True] and not state.failed.any() and state.track_state[0] == -1
    assert state.poses[0].tolist() == pytest.approx(POSES[0].tolist())  # last seen pose kept, drawn grey
    assert set(rig.view.complaints) == {"/robot_poses", "/trial/failures", "/tracker/tracks"}
    rig.tracks_pub.publish(String(data='{"stamp_ns": 1, "cycle": 0, "state": [0, 1, 2], "detections": 2}'))
    rig.failure_pub.publish(FailureEvent(robot_id=1, cause="random"))
    assert rig.spin_until(lambda: state.track_state.tolist() == [0, 1, 2] and bool(state.failed[1]))
    rig.go_pub.publish(CycleGo(cycle=3, stop=False))  # not a new trial
    rig.go_pub.publish(CycleGo(cycle=0, stop=False, failed=[2]))  # new trial; robot 2 fails at its start
    assert rig.spin_until(lambda: state.failed.tolist() == [False, False, True])
