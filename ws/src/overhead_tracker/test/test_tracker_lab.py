"""The tracker node as a lab runs it: a video file at its own rate and stamps, its end, ``~/reset``, ArUco ids.

Real rclpy nodes in one process, frames rendered by ``flocking_core.vision.render`` (a target's extra
tags are the renderer's robots beyond the tracked ones: their ids are outside 0..robots-1).
"""
from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator

import cv2
import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import Calibration, CameraModel, save_calibration
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.world.layout import with_robot_count

ROBOTS = 4
WAIT_S = 15.0
# robots lined up along +x (the position-mode numbering rule), the last two are a target's tags (ids 4, 5)
POSES = np.array([[1.0, 1.2, 0.0], [1.8, 2.0, 1.0], [2.6, 1.0, -2.0], [3.4, 2.2, 2.5], [5.0, 5.0, 0.0],
                  [5.6, 5.0, 0.0]])


def render(mode: str, poses: np.ndarray) -> np.ndarray:
    """Return a 1080p frame of ``poses`` with ``mode`` markers."""
    world = with_robot_count("obs1", len(poses))
    frame = Renderer(world, load_robot("moorebot"), CameraModel.default(world.arena_side),
                     RenderConfig(marker_mode=mode, seed=3)).render(poses, frame=0)
    assert frame is not None
    return frame


class Rig:
    """A tracker node with ``params`` and a host node that listens to its outputs and calls ``~/reset``."""

    def __init__(self, ctx: Any, params: dict[str, Any]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import CameraInfo, Image
        from std_srvs.srv import Trigger

        from flocking_ros.adapter import RELIABLE, SENSOR
        from overhead_tracker.tracker_node import TrackerNode

        self.tracker = TrackerNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        self.host = Node("tracker_lab_test", context=ctx)
        self.image_pub = self.host.create_publisher(Image, "/camera/image_raw", SENSOR)
        self.info_pub = self.host.create_publisher(CameraInfo, "/camera/camera_info", SENSOR)
        self.poses: list[Any] = []
        self.diagnostics: list[Any] = []
        self.host.create_subscription(PoseArray, "/robot_poses", self.poses.append, RELIABLE)
        self.host.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, RELIABLE)
        self.reset = self.host.create_client(Trigger, "/overhead_tracker/reset")
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.host)

    def _on_diagnostics(self, msg: Any) -> None:
        self.diagnostics.append(msg.status[0])

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not done():
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def call_reset(self) -> Any:
        from std_srvs.srv import Trigger

        assert self.spin_until(self.reset.service_is_ready)
        future = self.reset.call_async(Trigger.Request())
        assert self.spin_until(future.done)
        return future.result()

    def send(self, image: np.ndarray, stamp: int) -> None:
        from flocking_ros.image_io import camera_info_msg, image_to_msg

        cal = Calibration.from_camera(CameraModel.default(with_robot_count("obs1", ROBOTS).arena_side))
        self.info_pub.publish(camera_info_msg(cal, stamp))
        self.image_pub.publish(image_to_msg(image, stamp))


@contextlib.contextmanager
def rig(env: ContextManager[None], tmp_path: Path, **params: Any) -> Iterator[Rig]:
    import rclpy
    from rclpy.context import Context

    path = tmp_path / "calibration.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default(with_robot_count("obs1", ROBOTS).arena_side)), path)
    base = {"world": "obs1", "robots": ROBOTS, "calibration": str(path), "camera_timeout": 30.0,
            "sensing_gate": "always", "init_topic": ""}
    with env:
        ctx = Context()
        rclpy.init(context=ctx)
        node = Rig(ctx, dict(base, **params))
        try:
            yield node
        finally:
            node.executor.shutdown()
            node.tracker.destroy_node()
            node.host.destroy_node()
            rclpy.try_shutdown(context=ctx)


def test_video_file_plays_at_its_own_rate_with_its_stamps_and_ends_once(
        ros_env_factory: Callable[[int], ContextManager[None]], tmp_path: Path) -> None:
    frame = render("aruco", POSES)  # ArUco: the ids initialise the tracks, no reset needed
    video = tmp_path / "overhead.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 15.0, (frame.shape[1], frame.shape[0]))
    for _ in range(12):  # 0.8 s at the file's 15 frames/s
        writer.write(frame)
    writer.release()
    with rig(ros_env_factory(96), tmp_path, source=str(video), marker_mode="aruco") as lab:
        assert lab.spin_until(lambda: lab.tracker.stats.ended != "")
        assert lab.spin_until(lambda: len(lab.poses) == 12 and any(s.level == b"\x03" for s in lab.diagnostics))
        stamps = np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in lab.poses])
        assert np.allclose(np.diff(stamps), 1 / 15, atol=2e-3)  # the file's timestamps, not read times
        ended = [s for s in lab.diagnostics if s.level == b"\x03"][-1]
        assert "ended after 12 frames" in ended.message and lab.tracker.stats.refused == 0
        tracked = lab.poses[-1].poses
        assert max(np.hypot(p.position.x - x, p.position.y - y) for p, (x, y, _) in zip(tracked, POSES)) < 0.01
        lab.spin_until(lambda: False, timeout=1.2)  # a further diagnostics period: still STALE, nothing refused
        assert lab.diagnostics[-1].level == b"\x03" and lab.tracker.stats.refused == 0


def test_reset_answers_after_trying_with_the_numbering_or_the_reason(
        ros_env_factory: Callable[[int], ContextManager[None]], tmp_path: Path) -> None:
    with rig(ros_env_factory(97), tmp_path) as lab:
        early = lab.call_reset()
        assert not early.success and "no frame from the camera" in early.message
        assert lab.spin_until(lambda: lab.image_pub.get_subscription_count() > 0)
        crowded = render("position", POSES[:ROBOTS + 1])  # one marker too many in view
        lab.send(crowded, 1_000_000_000)
        assert lab.spin_until(lambda: lab.tracker.stats.frames >= 1)
        refused = lab.call_reset()
        assert not refused.success and "need exactly 4 detections" in refused.message and "got 5" in refused.message
        lab.send(render("position", POSES[:ROBOTS][::-1].copy()), 1_100_000_000)
        assert lab.spin_until(lambda: lab.tracker.stats.frames >= 2)
        done = lab.call_reset()
        assert done.success and "robot 0: x 1.0" in done.message and "robot 3: x 3.4" in done.message
        assert lab.tracker.pipeline.initialised


@pytest.mark.parametrize("extra_tags", [0, 2])
def test_aruco_initialises_itself_and_ignores_a_targets_ids(
        ros_env_factory: Callable[[int], ContextManager[None]], tmp_path: Path, extra_tags: int) -> None:
    with rig(ros_env_factory(98 + extra_tags), tmp_path, marker_mode="aruco") as lab:
        assert lab.spin_until(lambda: lab.image_pub.get_subscription_count() > 0)
        lab.send(render("aruco", POSES[:ROBOTS + extra_tags]), 2_000_000_000)
        assert lab.spin_until(lambda: len(lab.poses) >= 1)
        tracked = lab.poses[-1].poses
        assert len(tracked) == ROBOTS
        assert max(np.hypot(p.position.x - x, p.position.y - y) for p, (x, y, _) in zip(tracked, POSES)) < 0.01
        result = lab.call_reset()  # a reset in ArUco mode re-reads the ids; the target's are reported
        assert result.success and (("ignored marker ids" in result.message) == (extra_tags > 0))
