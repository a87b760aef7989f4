"""The tracker node on a camera driver's frames from another process: yuv422 and compressed JPEG through DDS.

A separate process (``swarm_sim.camera_node``, the simulated lab camera, 1080p, with the camera DDS profile a
driver needs) renders the poses published here as yuv422 ``Image`` frames on ``/camera/image_raw`` or as JPEG
``CompressedImage`` on ``/camera/image_raw/compressed``; the tracker node (in this process, ``transport`` raw
or compressed) tracks them and publishes ``/robot_poses``, which must match the rendered poses within 10 mm.
Malformed messages sent on the same topic meanwhile (a yuv422 frame of odd width, a corrupt JPEG, a depth
image) are refused with their reason, and the node goes on tracking the camera's frames.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, ContextManager

import numpy as np
import pytest

from flocking_core.ld.robot import load_robot
from flocking_core.world.layout import with_robot_count
from flocking_core.world.start import start_poses

ROBOTS = 5
POS_TOL = 0.01  # m
START_S = 90.0  # s: bounded wait for the camera process (imports, renderer warm-up) on a loaded machine
WAIT_S = 30.0  # s: bounded wait for tracked poses or a refusal


def _camera(calibration: Path, extra: list[str]) -> subprocess.Popen[bytes]:
    """Start the camera node process (10 Hz, no dropped frames) with the camera DDS profile."""
    from flocking_ros.camera_dds import camera_dds_env

    command = [sys.executable, "-m", "swarm_sim.camera_node", "--ros-args", "-p", "world:=obs1", "-p", "rate:=10.0",
               "-p", "drop_probability:=0.0", "-p", f"calibration_out:={calibration}"]
    for item in extra:
        command += ["-p", item]
    return subprocess.Popen(command, env=dict(os.environ, **camera_dds_env()), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _wait(done: Callable[[], bool], timeout: float, spin: Callable[[], None]) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if done():
            return True
        spin()
    return done()


def _bad_messages(transport: str) -> list[tuple[Any, str]]:
    """Malformed messages for ``transport`` and the reason each must be refused with."""
    from sensor_msgs.msg import CompressedImage, Image

    from flocking_ros.adapter import to_stamp

    stamp = to_stamp(time.time_ns())
    if transport == "raw":
        odd = Image(encoding="yuv422", width=7, height=4, step=14, data=bytes(56))
        short = Image(encoding="uyvy", width=8, height=4, step=16, data=bytes(10))
        cases = [(odd, "odd width 7"), (short, "10 bytes, expected")]
    else:
        corrupt = CompressedImage(format="bgr8; jpeg compressed bgr8", data=b"\xff\xd8" + bytes(300))
        depth = CompressedImage(format="16UC1; compressedDepth png", data=b"\x89PNG" + bytes(20))
        cases = [(corrupt, "cannot be decoded"), (depth, "compressedDepth")]
    for msg, _ in cases:
        msg.header.stamp = stamp
    return cases


class Rig:
    """The tracker node (transport ``transport``) and a test node: start poses out, tracked poses and refusals in."""

    def __init__(self, ctx: Any, calibration: Path, transport: str, truth: np.ndarray) -> None:
        from geometry_msgs.msg import PoseArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import CompressedImage, Image

        from flocking_ros.adapter import RELIABLE, SENSOR, poses_from_pose_array
        from overhead_tracker.tracker_node import TrackerNode

        self.truth = truth
        self.tracker = TrackerNode(context=ctx, parameter_overrides=[
            Parameter("world", value="obs1"), Parameter("robots", value=ROBOTS),
            Parameter("calibration", value=str(calibration)), Parameter("sensing_gate", value="always"),
            Parameter("transport", value=transport)])
        self.host = Node("intake_test", context=ctx)
        self.poses_pub = self.host.create_publisher(PoseArray, "/sim/poses", RELIABLE)
        kind, topic = (Image, "/camera/image_raw") if transport == "raw" else \
            (CompressedImage, "/camera/image_raw/compressed")
        self.bad_pub = self.host.create_publisher(kind, topic, SENSOR)
        self.tracked: list[np.ndarray] = []
        self.host.create_subscription(PoseArray, "/robot_poses",
                                      lambda m: self.tracked.append(poses_from_pose_array(m)), RELIABLE)
        self.refused: list[str] = []
        intake = self.tracker.camera_topics
        assert intake is not None  # the node subscribes to the camera topics (no ``source``)
        self.intake = intake
        self.passed_on = self.intake.on_refuse
        self.intake.on_refuse = self._on_refuse  # observed on their way to the node's own refusal handling
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.host)
        self.msg = PoseArray()
        self.msg.header.frame_id = "world"

    def _on_refuse(self, reason: str) -> None:
        self.refused.append(reason)
        self.passed_on(reason)

    def spin(self) -> None:
        """Publish the poses the camera renders (the simulator's part; the tracker's start poses), spin once."""
        from flocking_ros.adapter import fill_pose_array

        fill_pose_array(self.msg, self.truth, time.time_ns())
        self.poses_pub.publish(self.msg)
        self.executor.spin_once(timeout_sec=0.05)

    def close_to_truth(self) -> bool:
        """Whether the latest /robot_poses are within POS_TOL of the rendered poses."""
        last = self.tracked[-1] if self.tracked else np.full((ROBOTS, 3), np.nan)
        return bool(np.all(np.isfinite(last)) and np.max(np.hypot(*(last[:, :2] - self.truth[:, :2]).T)) < POS_TOL)

    def close(self) -> None:
        """Destroy both nodes."""
        self.executor.shutdown()
        self.tracker.destroy_node()
        self.host.destroy_node()


def _stop(process: subprocess.Popen[bytes]) -> None:
    process.send_signal(2)
    try:
        process.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


@pytest.mark.parametrize("transport,params", [("raw", ["encoding:=yuv422"]),
                                              ("compressed", ["transport:=compressed", "jpeg_quality:=90"])])
def test_tracker_follows_a_separate_camera_process(ros_env_factory: Callable[[int], ContextManager[None]],
                                                   tmp_path: Path, transport: str, params: list[str]) -> None:
    import rclpy
    from rclpy.context import Context

    truth = start_poses(with_robot_count("obs1", ROBOTS), load_robot("moorebot"), 12)
    calibration = tmp_path / "calibration.yaml"
    with ros_env_factory(51 if transport == "raw" else 52):
        camera = _camera(calibration, params)
        ctx = Context()
        rclpy.init(context=ctx)
        rig: Rig | None = None
        try:
            assert _wait(calibration.exists, START_S, lambda: time.sleep(0.1)), f"no calibration ({camera.poll()})"
            rig = Rig(ctx, calibration, transport, truth)
            assert _wait(rig.close_to_truth, START_S, rig.spin), f"not within {POS_TOL} m: {rig.tracked[-1:]}"
            assert rig.intake.transport == transport
            for bad, reason in _bad_messages(transport):
                def refused_yet(bad: Any = bad, reason: str = reason) -> bool:
                    # best-effort: a frame can be dropped behind the camera's, so resend until it is refused
                    if any(reason in r for r in rig.refused):
                        return True
                    rig.bad_pub.publish(bad)
                    return False

                assert _wait(refused_yet, WAIT_S, rig.spin), (reason, rig.refused)
            count = len(rig.tracked)
            assert _wait(lambda: len(rig.tracked) > count + 2 and rig.close_to_truth(), WAIT_S, rig.spin)
        finally:
            if rig is not None:
                rig.close()
            rclpy.try_shutdown(context=ctx)
            _stop(camera)
