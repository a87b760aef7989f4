"""Camera frames into the tracker node: a camera driver's topics, decoded off the executor thread.

``CameraTopics(node, calibration, on_frame, on_refuse)`` subscribes to image_transport's topic names: with the
node's ``transport`` parameter ``raw`` (default) ``/camera/image_raw`` (sensor_msgs/Image: bgr8, rgb8, mono8,
bgra8, rgba8, yuv422/uyvy, yuv422_yuy2/yuyv, the 8-bit Bayer mosaics), with ``compressed``
``/camera/image_raw/compressed`` (sensor_msgs/CompressedImage, JPEG or PNG); and ``/camera/camera_info``.
QoS ``INTAKE`` (best effort, keep last ``BACKLOG``: matches best-effort sensor-data drivers and reliable ones
alike), or ``FRAMES_RELIABLE`` with ``reliable`` (then only a reliable publisher matches). It also keeps
freed frame buffers in the process (``flocking_ros.camera_dds.retain_frame_buffers``) and sets OpenCV's
worker threads to the node's ``opencv_threads``.

The subscription callback only keeps the message as the newest one waiting; a decode thread turns it into
the grey frame the detectors need (``flocking_ros.image_io``, the cheapest route per encoding; OpenCV releases
the GIL, so decoding overlaps the tracking of the previous frame) and hands it back through a guard
condition: ``on_frame(image, stamp_ns)`` (the driver's capture stamp) and ``on_refuse(reason)`` (an
unreadable message, a camera_info of another size than the calibration) run on the executor thread like the
node's other callbacks. Nothing queues without bound: DDS keeps the newest ``BACKLOG`` frames, at most
``BACKLOG`` messages wait to be decoded (the oldest gives way), and a decoded frame still waiting for the
tracker when the next one is decoded is replaced by it (refusals are always handed on); frames given way
are counted in ``superseded``. A burst of two frames is tracked whole; a tracker slower than the camera
tracks the newest frames. With ``reliable`` (a simulated lab's camera: lockstep waits for every frame's
poses) no frame gives way to a newer one, up to ``RELIABLE_BACKLOG`` waiting. Frames are handed on in
arrival order (the driver's capture order); the tracker
refuses a frame older than the last.
"""
from __future__ import annotations

import threading
from collections import deque
from typing import Any, Callable

import cv2
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from flocking_core.vision.camera import Calibration
from flocking_ros.adapter import FRAMES_RELIABLE, QUIET_SUB, stamp_ns
from flocking_ros.camera_dds import retain_frame_buffers
from flocking_ros.image_io import image_from_compressed, image_from_msg

FrameCallback = Callable[[np.ndarray, int], object]  # (image, capture stamp ns)
RefuseCallback = Callable[[str], None]  # (why the frame was refused)
TRANSPORTS = {"raw": (Image, "/camera/image_raw"), "compressed": (CompressedImage, "/camera/image_raw/compressed")}
BACKLOG = 2  # frames kept by DDS and waiting to be decoded before the oldest gives way
RELIABLE_BACKLOG = 30  # with reliable frames: every frame is tracked, up to a second of them waiting
IDLE_CHECK_S = 1.0  # s: how often an idle decode thread checks that its node's context is still up
INTAKE = QoSProfile(depth=BACKLOG, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)


def limit_opencv_threads(node: Node) -> None:
    """Set OpenCV's worker threads to the node's ``opencv_threads`` (0: OpenCV's default, one per core).

    OpenCV's idle workers spin (sched_yield) between calls: 20-25 % of a core at 30 fps for no gain.
    """
    threads = int(node.get_parameter("opencv_threads").value)
    if threads:
        cv2.setNumThreads(threads)


class CameraTopics:
    """The driver's image and camera_info subscriptions of a tracker node (see the module doc)."""

    def __init__(self, node: Node, calibration: Calibration | None, on_frame: FrameCallback,
                 on_refuse: RefuseCallback, reliable: bool = False) -> None:
        self.transport = str(node.get_parameter("transport").value)
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got '{self.transport}'")
        self.calibration = calibration
        self.on_frame, self.on_refuse = on_frame, on_refuse
        self.camera_info_error = ""
        self.superseded = 0  # frames replaced by a newer one before they were decoded or tracked
        self.backlog = RELIABLE_BACKLOG if reliable else BACKLOG
        self._context = node.context
        self._lock = threading.Condition()
        self._waiting: deque[Any] = deque()  # messages not yet decoded, oldest first
        self._decoded: deque[tuple[np.ndarray, int] | str] = deque()  # refusals and at most one frame, oldest first
        retain_frame_buffers()  # frame-sized buffers stay in the process: no page faults per frame
        limit_opencv_threads(node)
        self._guard = node.create_guard_condition(self._hand_on)
        kind, topic = TRANSPORTS[self.transport]
        qos = FRAMES_RELIABLE if reliable else INTAKE
        node.create_subscription(kind, topic, self._on_image, qos, event_callbacks=QUIET_SUB)
        node.create_subscription(CameraInfo, "/camera/camera_info", self._on_camera_info, qos,
                                 event_callbacks=QUIET_SUB)
        self._thread = threading.Thread(target=self._decode_loop, name="camera_decode", daemon=True)
        self._thread.start()

    def _on_image(self, msg: Image | CompressedImage) -> None:
        if self.camera_info_error:
            self.on_refuse(self.camera_info_error)
            return
        with self._lock:
            self._push(self._waiting, msg)
            self._lock.notify()

    def _push(self, queue: deque[Any], item: Any) -> None:
        """Append ``item``, dropping the oldest beyond ``backlog`` (call with the lock held)."""
        queue.append(item)
        if len(queue) > self.backlog:
            queue.popleft()
            self.superseded += 1

    def _decode_loop(self) -> None:
        """Run the decode thread: each waiting message, oldest first -> a grey frame or a refusal, handed on."""
        while True:
            with self._lock:
                while not self._waiting:
                    if not self._context.ok():
                        return
                    self._lock.wait(IDLE_CHECK_S)
                msg = self._waiting.popleft()
            result = self._decode(msg)
            with self._lock:
                if not isinstance(result, str) and self.backlog == BACKLOG:
                    # best effort: a newer frame replaces one the tracker has not taken yet
                    frames = [r for r in self._decoded if not isinstance(r, str)]
                    self.superseded += len(frames)
                    self._decoded = deque(r for r in self._decoded if isinstance(r, str))
                self._push(self._decoded, result)
            try:
                self._guard.trigger()
            except RuntimeError:  # rclpy's InvalidHandle: the node and its guard condition are gone
                return

    def _decode(self, msg: Image | CompressedImage) -> tuple[np.ndarray, int] | str:
        """Return (grey frame, capture stamp ns) of ``msg``, or why it cannot be read."""
        try:
            if isinstance(msg, CompressedImage):
                return image_from_compressed(msg, grey=True), stamp_ns(msg.header.stamp)
            return image_from_msg(msg, grey=True), stamp_ns(msg.header.stamp)
        except ValueError as error:
            return str(error)

    def _hand_on(self) -> None:
        """Executor thread: give the decoded frames, oldest first, to ``on_frame`` (refusals to ``on_refuse``)."""
        while True:
            with self._lock:
                if not self._decoded:
                    return
                result = self._decoded.popleft()
            if isinstance(result, str):
                self.on_refuse(result)
            else:
                self.on_frame(*result)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        cal = self.calibration
        if cal is not None and (msg.width, msg.height) != (cal.width, cal.height):
            self.camera_info_error = (f"camera_info is {msg.width}x{msg.height}, "
                                      f"the calibration {cal.width}x{cal.height}")
        else:
            self.camera_info_error = ""
