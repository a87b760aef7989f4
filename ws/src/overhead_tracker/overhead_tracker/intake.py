"""Camera frames into the tracker node: ``/camera/image_raw`` and ``/camera/camera_info`` from a camera driver.

``CameraTopics(node, calibration, on_frame, on_refuse)`` subscribes to the driver's topics and calls
``on_frame(image, stamp_ns)`` with each readable frame (an 8-bit OpenCV array, BGR or grey, stamped
with the driver's capture stamp) or ``on_refuse(reason)`` with why a frame cannot be tracked (an
unreadable message, a camera_info of another size than the calibration).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from flocking_core.vision.camera import Calibration
from flocking_ros.adapter import FRAMES, FRAMES_RELIABLE, QUIET_SUB, stamp_ns
from flocking_ros.image_io import image_from_msg

FrameCallback = Callable[[np.ndarray, int], object]  # (image, capture stamp ns)
RefuseCallback = Callable[[str], None]  # (why the frame was refused)


class CameraTopics:
    """The driver's image and camera_info subscriptions of a tracker node (see the module doc)."""

    def __init__(self, node: Node, calibration: Calibration | None, on_frame: FrameCallback,
                 on_refuse: RefuseCallback, reliable: bool = False) -> None:
        self.calibration = calibration
        self.on_frame, self.on_refuse = on_frame, on_refuse
        self.camera_info_error = ""
        qos = FRAMES_RELIABLE if reliable else FRAMES
        node.create_subscription(Image, "/camera/image_raw", self._on_image, qos, event_callbacks=QUIET_SUB)
        node.create_subscription(CameraInfo, "/camera/camera_info", self._on_camera_info, qos,
                                 event_callbacks=QUIET_SUB)

    def _on_image(self, msg: Image) -> None:
        if self.camera_info_error:
            self.on_refuse(self.camera_info_error)
            return
        try:
            image = image_from_msg(msg)
        except ValueError as error:
            self.on_refuse(str(error))
            return
        self.on_frame(image, stamp_ns(msg.header.stamp))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cal = self.calibration
        if cal is not None and (msg.width, msg.height) != (cal.width, cal.height):
            self.camera_info_error = (f"camera_info is {msg.width}x{msg.height}, "
                                      f"the calibration {cal.width}x{cal.height}")
        else:
            self.camera_info_error = ""
