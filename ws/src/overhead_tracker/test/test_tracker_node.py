"""The tracker node end to end, in process: rendered 1080p frames in, sensing and tracked poses out.

The test publishes the start poses on ``/sim/poses`` (as the simulator does on a reposition), then
rendered frames of known poses as Image + CameraInfo, and checks each robot's ``range_bearing`` and
``odom`` and ``/robot_poses`` against the ground-truth emulation. Stated accuracy (default camera,
exact calibration, noise 3 grey levels): positions and ranges within 10 mm, headings within 0.1 rad,
bearings within 0.1 rad, IR within 0.1 m (the marker's heading error dominates both). Bad input (wrong
encoding, wrong size, black frame) gives no sensing and a diagnostics error, and the node goes on
tracking the next good frame.
"""
from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any, Callable, ContextManager, Iterator

import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.vision.camera import Calibration, CameraModel, save_calibration
from flocking_core.vision.render import RenderConfig, Renderer
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import with_robot_count
from flocking_core.world.sensing import SENSOR_RANGE, IrCaster, emulate_range_bearing

ROBOTS = 5
POS_TOL = 0.01  # m
BEARING_TOL = 0.1  # rad
HEADING_TOL = 0.1  # rad: one frame of the position marker's heading dot (about 3 deg seen here)
IR_TOL = 0.1  # m: an IR ray 0.8 m long moves 2.4 cm sideways per 0.03 rad of heading error; grazing hits amplify it
WAIT_S = 10.0  # bounded wait for any expected message


class Harness:
    """The tracker node and a test node (publishers of frames and start poses, subscribers of the outputs)."""

    def __init__(self, ctx: Any, calibration_path: Path, source: str = "") -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import CameraInfo, Image

        from flocking_interfaces.msg import IrReadings, Odometry2D, RangeBearingArray
        from flocking_ros.adapter import RELIABLE, SENSOR
        from overhead_tracker.tracker_node import TrackerNode

        params = [Parameter("world", value="obs1"), Parameter("robots", value=ROBOTS),
                  Parameter("calibration", value=str(calibration_path)), Parameter("camera_timeout", value=30.0),
                  Parameter("source", value=source), Parameter("sensing_gate", value="always")]
        self.tracker = TrackerNode(context=ctx, parameter_overrides=params)
        self.host = Node("tracker_test", context=ctx)
        self.image_pub = self.host.create_publisher(Image, "/camera/image_raw", SENSOR)
        self.info_pub = self.host.create_publisher(CameraInfo, "/camera/camera_info", SENSOR)
        self.init_pub = self.host.create_publisher(PoseArray, "/sim/poses", RELIABLE)
        self.got: dict[str, Any] = {}
        for k in range(ROBOTS):
            self._listen(RangeBearingArray, f"/robot_{k}/range_bearing", SENSOR)
            self._listen(Odometry2D, f"/robot_{k}/odom", SENSOR)
            self._listen(IrReadings, f"/robot_{k}/ir", SENSOR)
        self._listen(PoseArray, "/robot_poses", RELIABLE)
        self._listen(DiagnosticArray, "/diagnostics", RELIABLE)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.host)

    def _listen(self, kind: Any, topic: str, qos: Any) -> None:
        self.host.create_subscription(kind, topic, lambda msg: self.got.__setitem__(topic, msg), qos)

    def spin_until(self, done: Callable[[], bool], timeout: float = WAIT_S) -> bool:
        """Spin both nodes until ``done()`` or ``timeout`` s (wall)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return done()

    def send(self, image: np.ndarray, stamp: int, encoding: str = "") -> None:
        """Publish ``image`` as Image (+ the CameraInfo of the default camera at its size) stamped ``stamp`` ns."""
        from flocking_ros.image_io import camera_info_msg, image_to_msg

        msg = image_to_msg(image, stamp)
        msg.encoding = encoding or msg.encoding
        size = CameraModel.default(with_robot_count("obs1", ROBOTS).arena_side, image.shape[1], image.shape[0])
        self.info_pub.publish(camera_info_msg(Calibration.from_camera(size), stamp))
        self.image_pub.publish(msg)

    def stamp_of(self, topic: str) -> int:
        """Return the header stamp (ns) of the last message on ``topic``, -1 if none."""
        from flocking_ros.adapter import stamp_ns

        msg = self.got.get(topic)
        return -1 if msg is None else stamp_ns(msg.header.stamp)

    def close(self) -> None:
        """Destroy both nodes."""
        self.executor.shutdown()
        self.tracker.destroy_node()
        self.host.destroy_node()


@contextlib.contextmanager
def _rig(env: ContextManager[None], tmp_path: Path, source: str = "") -> Iterator[Harness]:
    import rclpy
    from rclpy.context import Context

    world = with_robot_count("obs1", ROBOTS)
    path = tmp_path / "calibration.yaml"
    save_calibration(Calibration.from_camera(CameraModel.default(world.arena_side)), path)
    with env:
        ctx = Context()
        rclpy.init(context=ctx)
        rig = Harness(ctx, path, source)
        try:
            yield rig
        finally:
            rig.close()
            rclpy.try_shutdown(context=ctx)


@pytest.fixture()
def harness(ros_env_factory: Callable[[int], ContextManager[None]], tmp_path: Path) -> Iterator[Harness]:
    with _rig(ros_env_factory(94), tmp_path) as rig:
        yield rig


def _start(rig: Harness, truth: np.ndarray) -> None:
    assert rig.spin_until(lambda: rig.init_pub.get_subscription_count() > 0 and
                          rig.image_pub.get_subscription_count() > 0 and
                          all(p.get_subscription_count() > 0 for p in rig.tracker.sensing.rb_pubs))
    _publish_init(rig, truth)
    assert rig.spin_until(lambda: rig.tracker.pending_init is not None)  # applied with the next frame


def _publish_init(rig: Harness, poses: np.ndarray) -> None:
    from geometry_msgs.msg import PoseArray

    from flocking_ros.adapter import fill_pose_array

    msg = PoseArray()
    msg.header.frame_id = "world"
    fill_pose_array(msg, poses, 1_000_000_000)
    rig.init_pub.publish(msg)


def _deliver(rig: Harness, image: np.ndarray, stamp: int, topic: str = "/robot_0/range_bearing") -> bool:
    """Send ``image`` (re-sent with later stamps, up to 5 times) until ``topic`` carries a stamp >= ``stamp``."""
    for attempt in range(5):
        rig.send(image, stamp + attempt * 1_000_000)
        if rig.spin_until(lambda: rig.stamp_of(topic) >= stamp, timeout=2.0):
            return True
    return False


def test_sensing_from_rendered_frames_matches_the_ground_truth_emulation(harness: Harness) -> None:
    robot = load_robot("moorebot")
    world = with_robot_count("obs1", ROBOTS)
    renderer = Renderer(world, robot, CameraModel.default(world.arena_side), RenderConfig(seed=4))
    truth = start_poses(world, robot, 7)
    _start(harness, truth)
    moved = truth + np.array([0.01, -0.005, 0.02])  # the robots moved a little since the start
    frame = renderer.render(moved, frame=1)
    assert frame is not None
    stamp = 1_100_000_000
    assert _deliver(harness, frame, stamp)
    assert harness.spin_until(lambda: all(harness.stamp_of(f"/robot_{k}/range_bearing") >= stamp
                                          and harness.stamp_of(f"/robot_{k}/ir") >= stamp
                                          for k in range(ROBOTS)) and harness.stamp_of("/robot_poses") >= stamp)
    expected = emulate_range_bearing(moved, SENSOR_RANGE, world.goal_centre)
    for k in range(ROBOTS):
        rb = harness.got[f"/robot_{k}/range_bearing"]
        _, ranges, bear_x, bear_y, _, _ = expected[k]
        assert len(rb.range) == len(ranges)
        assert np.abs(np.asarray(rb.range) - ranges).max() < POS_TOL
        error = np.angle(np.exp(1j * (np.asarray(rb.bearing) - np.arctan2(bear_y, bear_x))))
        assert np.abs(error).max() < BEARING_TOL
        odom = harness.got[f"/robot_{k}/odom"]
        assert np.hypot(odom.x - moved[k, 0], odom.y - moved[k, 1]) < POS_TOL
        assert abs(np.angle(np.exp(1j * (odom.heading - moved[k, 2])))) < HEADING_TOL
    tracked = harness.got["/robot_poses"].poses
    assert max(np.hypot(p.position.x - x, p.position.y - y) for p, (x, y, _) in zip(tracked, moved)) < POS_TOL
    ir = IrCaster(world, robot).readings(moved[:, 0].copy(), moved[:, 1].copy(), moved[:, 2].copy())
    got_ir = np.array([harness.got[f"/robot_{k}/ir"].range for k in range(ROBOTS)])
    assert np.abs(got_ir - ir).max() < IR_TOL


def test_start_poses_reinitialise_only_on_a_jump(harness: Harness) -> None:
    robot = load_robot("moorebot")
    world = with_robot_count("obs1", ROBOTS)
    truth = start_poses(world, robot, 9)
    frame = Renderer(world, robot, CameraModel.default(world.arena_side), RenderConfig(seed=9)).render(truth)
    assert frame is not None
    _start(harness, truth)
    assert _deliver(harness, frame, 1_100_000_000)
    assert harness.tracker.pipeline.initialised and harness.tracker.pending_init is None
    _publish_init(harness, truth + np.array([0.05, 0.0, 0.0]))  # per-cycle ground truth: ignored
    harness.spin_until(lambda: False, timeout=0.3)
    assert harness.tracker.pending_init is None
    jumped = truth + np.array([0.5, 0.0, 0.0])
    _publish_init(harness, jumped)  # a reposition: new tracks from the next frame on
    assert harness.spin_until(lambda: harness.tracker.pending_init is not None)
    pending = harness.tracker.pending_init
    assert pending is not None and np.array_equal(pending, jumped)


def test_bad_frames_give_no_sensing_and_the_node_keeps_running(harness: Harness) -> None:
    robot = load_robot("moorebot")
    world = with_robot_count("obs1", ROBOTS)
    renderer = Renderer(world, robot, CameraModel.default(world.arena_side), RenderConfig(seed=5))
    truth = start_poses(world, robot, 8)
    _start(harness, truth)
    frame = renderer.render(truth, frame=1)
    assert frame is not None
    harness.send(frame, 2_000_000_000, "16UC1")
    harness.send(np.zeros_like(frame), 2_100_000_000)
    assert harness.spin_until(lambda: harness.tracker.stats.frames >= 2)
    assert harness.tracker.stats.refused == 1
    assert _diagnostics(harness).level == b"\x01"  # the black frame: every track coasting, nobody gets sensing
    harness.send(frame[:540, :960].copy(), 2_200_000_000)
    assert harness.spin_until(lambda: harness.tracker.stats.frames >= 3)
    status = _diagnostics(harness)
    assert status.level == b"\x02" and "960x540" in status.message
    assert all(harness.stamp_of(f"/robot_{k}/range_bearing") < 0 for k in range(ROBOTS))
    assert _deliver(harness, frame, 2_300_000_000)  # a good frame again: sensing resumes
    assert harness.got["/robot_0/range_bearing"].cycle == 0


def _diagnostics(rig: Harness) -> Any:
    """Return the next /diagnostics status of the tracker."""
    rig.got.pop("/diagnostics", None)
    assert rig.spin_until(lambda: "/diagnostics" in rig.got, timeout=3.0)
    return rig.got["/diagnostics"].status[0]
