"""The overhead camera node in-process: parameters, Image + CameraInfo with equal stamps, image_io round trips."""
from __future__ import annotations

import time
from typing import Any, Callable, ContextManager, Iterator

import numpy as np
import pytest


@pytest.fixture()
def context(ros_env_factory: Callable[[int], ContextManager[None]]) -> Iterator[Any]:
    """Give the test its own rclpy context in an isolated ROS environment."""
    import rclpy
    from rclpy.context import Context

    with ros_env_factory(87):
        ctx = Context()
        rclpy.init(context=ctx)
        yield ctx
        rclpy.try_shutdown(context=ctx)


def test_image_io_round_trip() -> None:
    """Convert images and calibrations to messages and back without loss; reject unreadable images."""
    from flocking_core.vision.camera import Calibration, CameraModel
    from flocking_ros.image_io import (
        ImageError,
        calibration_from_camera_info,
        camera_info_msg,
        image_from_msg,
        image_to_msg,
    )

    rng = np.random.default_rng(0)
    colour = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    grey = rng.integers(0, 256, (6, 8), dtype=np.uint8)
    msg = image_to_msg(colour, 1_500_000_001)
    assert (msg.encoding, msg.width, msg.height, msg.step) == ("bgr8", 8, 6, 24)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_001)
    assert np.array_equal(image_from_msg(msg), colour)
    assert np.array_equal(image_from_msg(image_to_msg(grey, 0)), grey)
    msg.encoding = "rgb8"
    assert np.array_equal(image_from_msg(msg), colour[:, :, ::-1])
    msg.encoding = "16UC1"
    with pytest.raises(ImageError, match="16UC1"):
        image_from_msg(msg)
    msg.encoding, msg.height = "bgr8", 7
    with pytest.raises(ImageError, match="bytes"):
        image_from_msg(msg)
    with pytest.raises(ImageError, match="uint8"):
        image_to_msg(colour.astype(np.float32), 0)
    cal = Calibration.from_camera(CameraModel.default())
    back = calibration_from_camera_info(camera_info_msg(cal, 0), cal.H)
    for a, b in ((back.K, cal.K), (back.dist, cal.dist), (back.H, cal.H)):
        np.testing.assert_allclose(a, b)
    assert (back.width, back.height) == (1920, 1080)


def test_camera_publishes_image_and_info(context: Any, tmp_path: Any) -> None:
    """Publish rendered frames of /sim/poses with camera_info of the same stamp; robots where projected."""
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CameraInfo, Image

    from flocking_core.vision.camera import load_calibration
    from flocking_ros.adapter import RELIABLE, SENSOR, fill_pose_array, stamp_ns
    from flocking_ros.image_io import image_from_msg
    from swarm_sim.camera_node import CameraNode

    cal_path = tmp_path / "cal.yaml"
    overrides = [Parameter("width", value=480), Parameter("height", value=270), Parameter("rate", value=20.0),
                 Parameter("drop_probability", value=0.0), Parameter("calibration_out", value=str(cal_path))]
    camera = CameraNode(context=context, parameter_overrides=overrides)
    probe = Node("camera_probe", context=context)
    images: list[Image] = []
    infos: list[CameraInfo] = []
    probe.create_subscription(Image, "/camera/image_raw", images.append, SENSOR)
    probe.create_subscription(CameraInfo, "/camera/camera_info", infos.append, SENSOR)
    pub = probe.create_publisher(PoseArray, "/sim/poses", RELIABLE)
    poses = np.array([[1.0, 1.0, 0.0], [5.0, 2.0, 1.5], [3.0, 5.5, -1.0]])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(camera)
    executor.add_node(probe)
    try:
        assert camera.describe_parameter("rate").floating_point_range
        assert camera.describe_parameter("width").integer_range
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and (len(images) < 2 or len(infos) < 2):
            msg = PoseArray()
            fill_pose_array(msg, poses, 0)
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
        assert len(images) >= 2 and len(infos) >= 2
        info_stamps = {stamp_ns(m.header.stamp) for m in infos}
        assert all(stamp_ns(m.header.stamp) in info_stamps for m in images[:-1])
        frame = image_from_msg(images[0])
        assert frame.shape == (270, 480, 3) and images[0].encoding == "bgr8"
        assert (infos[0].width, infos[0].height) == (480, 270)
        np.testing.assert_allclose(np.reshape(infos[0].k, (3, 3)), camera.camera.K)
        cal = load_calibration(cal_path)
        uv = np.rint(cal.world_to_pixels(poses[:, :2])).astype(int)
        assert (frame[uv[:, 1], uv[:, 0]].min(axis=1) > 75).all()  # a bright marker at each robot (floor <= 40)
    finally:
        executor.shutdown()
        probe.destroy_node()
        camera.destroy_node()


def test_camera_rejects_bad_parameters(context: Any) -> None:
    """Refuse a malformed occluder or marker mode with a message naming the parameter."""
    from rclpy.parameter import Parameter

    from flocking_core.checks import ModelError
    from swarm_sim.camera_node import CameraNode

    with pytest.raises(ValueError, match="occlusion"):
        CameraNode(context=context, parameter_overrides=[Parameter("occlusion", value=[1.0, 2.0, 3.0])])
    with pytest.raises(ModelError, match="marker_mode"):
        CameraNode(context=context, parameter_overrides=[Parameter("marker_mode", value="qr")])
    for name, value in (("encoding", "yuv999"), ("transport", "theora"), ("compressed_format", "webp")):
        with pytest.raises(ValueError, match=name):
            CameraNode(context=context, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.parametrize("params,kind", [({"encoding": "yuv422"}, "raw"), ({"encoding": "bayer_grbg8"}, "raw"),
                                         ({"transport": "compressed", "jpeg_quality": 80}, "compressed"),
                                         ({"transport": "compressed", "compressed_format": "png", "mono": True},
                                          "compressed")])
def test_camera_publishes_drivers_encodings(context: Any, params: dict[str, Any], kind: str) -> None:
    """Publish the encodings and the compressed transport of real drivers; robots bright where projected."""
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import CompressedImage, Image

    from flocking_ros.adapter import RELIABLE, SENSOR, fill_pose_array
    from flocking_ros.image_io import image_from_compressed, image_from_msg
    from swarm_sim.camera_node import CameraNode

    overrides = [Parameter("width", value=480), Parameter("height", value=270), Parameter("rate", value=20.0),
                 Parameter("drop_probability", value=0.0)] + [Parameter(k, value=v) for k, v in params.items()]
    camera = CameraNode(context=context, parameter_overrides=overrides)
    probe = Node("camera_probe", context=context)
    frames: list[Any] = []
    if kind == "raw":
        probe.create_subscription(Image, "/camera/image_raw", frames.append, SENSOR)
    else:
        probe.create_subscription(CompressedImage, "/camera/image_raw/compressed", frames.append, SENSOR)
    pub = probe.create_publisher(PoseArray, "/sim/poses", RELIABLE)
    poses = np.array([[1.0, 1.0, 0.0], [5.0, 2.0, 1.5], [3.0, 5.5, -1.0]])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(camera)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and not frames:
            msg = PoseArray()
            fill_pose_array(msg, poses, 0)
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
        assert frames
        if kind == "raw":
            assert frames[0].encoding == params["encoding"]
            grey = image_from_msg(frames[0], grey=True)
        else:
            assert frames[0].format.startswith("mono8; png" if params.get("mono") else "bgr8; jpeg")
            grey = image_from_compressed(frames[0], grey=True)
        uv = np.rint(camera.calibration.world_to_pixels(poses[:, :2])).astype(int)
        assert grey.shape == (270, 480) and (grey[uv[:, 1], uv[:, 0]] > 75).all()
    finally:
        executor.shutdown()
        probe.destroy_node()
        camera.destroy_node()
