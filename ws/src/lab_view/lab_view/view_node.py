"""``lab_view`` node: a live view of the lab for RViz (TF, markers) and, optionally, Foxglove.

Inputs: ``pose_topic`` (default ``/robot_poses``, geometry_msgs/PoseArray, frame ``world``, robot k
= pose k, a NaN row = not seen), ``/trial/failures`` (FailureEvent: the robot is drawn failed until
the next trial), ``/sim/go`` (CycleGo: cycle 0 without stop starts a new trial), ``/trial/status``
(TrialStatus), ``/tracker/tracks`` (std_msgs/String JSON, state per robot 0 TRACKED 1 COASTING 2
LOST) and, only while a Foxglove client watches the camera, ``/tracker/image_annotated`` (bgr8).

Outputs: ``/tf`` (tf2_msgs/TFMessage, REP-105: ``world`` -> ``robot_<k>/base_link`` of every seen
robot, on each pose message, stamped with it); ``/lab/markers`` (visualization_msgs/MarkerArray,
transient local: the static layer once, the robots' layer at ``rate``; see ``lab_view.markers``);
with ``foxglove:=true`` a Foxglove WebSocket server (``lab_view.foxglove_view``). Bad input is logged
(rate-limited) and ignored; a Foxglove port that cannot be bound ends start-up with exit status 2.
"""
from __future__ import annotations

import importlib
import sys
from typing import Any, Callable

import cv2
from geometry_msgs.msg import PoseArray, TransformStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from flocking_core.ld.robot import load_robot
from flocking_core.world.layout import with_robot_count
from flocking_interfaces.msg import CycleGo, FailureEvent, TrialStatus
from flocking_ros.adapter import (
    LATCHED,
    QUIET_PUB,
    QUIET_SUB,
    RELIABLE,
    SENSOR,
    poses_from_pose_array,
    stamp_ns,
    to_stamp,
)
from flocking_ros.image_io import image_from_msg
from flocking_ros.spin import run_node
from flocking_ros.throttle import RateLimitedLog

from .foxglove_view import ARENA_PERIOD, FoxgloveView
from .layout import arena_of
from .markers import FRAME, robot_markers, static_markers
from .parameters import declare_parameters
from .state import BadInput, LabState, heading_quaternion, robot_frame

IMAGE_TOPIC = "/tracker/image_annotated"
JPEG_QUALITY = 80  # cv2.IMWRITE_JPEG_QUALITY of the Foxglove camera channel
# /lab/markers: both layers latched with history 1, so a late subscriber (depth >= 2) gets the static
# layer and the latest robots' layer; with LATCHED's depth 10 the robots' history could push out the static.
MARKERS_QOS = QoSProfile(depth=1, reliability=LATCHED.reliability, durability=LATCHED.durability)


def tf_message_type() -> Any | None:
    """``tf2_msgs.msg.TFMessage``, or None where no tf2_msgs is installed."""
    try:
        return importlib.import_module("tf2_msgs.msg").TFMessage
    except ImportError:
        return None


class LabViewNode(Node):
    """The lab view: see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("lab_view", **kwargs)
        declare_parameters(self)
        value = self.get_parameter
        self.radius = float(load_robot(str(value("robot_model").value)).radius)
        world = with_robot_count(str(value("world").value), int(value("robots").value))
        self.arena = arena_of(world)
        self.state = LabState(world.robots)
        self.foxglove: FoxgloveView | None = None
        if bool(value("foxglove").value):
            self.foxglove = FoxgloveView(str(value("foxglove_host").value), int(value("foxglove_port").value))
            self.get_logger().info(f"Foxglove view on ws://{value('foxglove_host').value}:{self.foxglove.port}")
        self.complaints: dict[str, RateLimitedLog] = {}
        self.image_sub: Any = None
        self.ticks = 0
        self.pose_topic = str(value("pose_topic").value)
        self._create_io(self.pose_topic)
        self.static_pub.publish(static_markers(self.arena, to_stamp(0)))
        rate = float(value("rate").value)
        self.arena_every = max(1, round(ARENA_PERIOD * rate))
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # the view's rate is wall time, also under use_sim_time
        self.create_timer(1.0 / rate, self._tick, clock=wall)
        self.get_logger().info(f"viewing {world.robots} robots in {world.name} from {value('pose_topic').value}")

    def _create_io(self, pose_topic: str) -> None:
        tf_type = tf_message_type()
        self.tf_type = tf_type
        self.tf_pub = self.create_publisher(tf_type, "/tf", RELIABLE, event_callbacks=QUIET_PUB) if tf_type else None
        if tf_type is None:
            self.get_logger().warning("tf2_msgs is not installed: no /tf (markers and Foxglove only)")
        self.static_pub = self.create_publisher(MarkerArray, "/lab/markers", MARKERS_QOS, event_callbacks=QUIET_PUB)
        self.robots_pub = self.create_publisher(MarkerArray, "/lab/markers", MARKERS_QOS, event_callbacks=QUIET_PUB)
        subscribe: Callable[..., Any] = self.create_subscription
        subscribe(PoseArray, pose_topic, self._on_poses, RELIABLE, event_callbacks=QUIET_SUB)
        subscribe(FailureEvent, "/trial/failures", self._on_failure, RELIABLE, event_callbacks=QUIET_SUB)
        subscribe(CycleGo, "/sim/go", self._on_go, RELIABLE, event_callbacks=QUIET_SUB)
        subscribe(TrialStatus, "/trial/status", self._on_status, RELIABLE, event_callbacks=QUIET_SUB)
        subscribe(String, "/tracker/tracks", self._on_tracks, RELIABLE, event_callbacks=QUIET_SUB)

    def _complain(self, topic: str, error: Exception) -> None:
        """Log a refused input on ``topic``, at most once per period per topic."""
        if topic not in self.complaints:
            self.complaints[topic] = RateLimitedLog(self.get_logger().warning)
        self.complaints[topic].emit(f"{topic}: {error}")

    # ------------------------------------------------------------------ inputs
    def _on_poses(self, msg: PoseArray) -> None:
        ns = stamp_ns(msg.header.stamp)
        try:
            if msg.header.frame_id not in ("", FRAME):
                raise BadInput(f"poses in frame '{msg.header.frame_id}', expected '{FRAME}': ignored")
            seen, broken = self.state.update_poses(poses_from_pose_array(msg), ns)
        except BadInput as error:
            self._complain(self.pose_topic, error)
            return
        if broken:
            self._complain(self.pose_topic, BadInput(f"non-finite pose of robot(s) {broken}: drawn as not seen"))
        if not seen:
            return
        if self.tf_pub is not None and self.tf_type is not None:
            self.tf_pub.publish(self.tf_type(transforms=[self._transform(k, msg) for k in seen]))
        if self.foxglove is not None:
            self.foxglove.log_transforms(self.state, seen, ns)

    def _transform(self, k: int, msg: PoseArray) -> TransformStamped:
        x, y, heading = self.state.poses[k].tolist()
        tf = TransformStamped()
        tf.header.stamp = msg.header.stamp
        tf.header.frame_id = FRAME
        tf.child_frame_id = robot_frame(k)
        tf.transform.translation.x, tf.transform.translation.y = x, y
        _, _, tf.transform.rotation.z, tf.transform.rotation.w = heading_quaternion(heading)
        return tf

    def _on_failure(self, msg: FailureEvent) -> None:
        try:
            self.state.fail(int(msg.robot_id))
        except BadInput as error:
            self._complain("/trial/failures", error)

    def _on_go(self, msg: CycleGo) -> None:
        if msg.cycle != 0 or msg.stop:
            return
        self.state.new_trial()
        for k in msg.failed:  # robots failing at the start of cycle 0 (their events came before this)
            self._on_failure(FailureEvent(robot_id=int(k), cause="cycle 0"))

    def _on_status(self, msg: TrialStatus) -> None:
        self.state.status = {"stamp_ns": stamp_ns(msg.header.stamp), "sim_time": msg.sim_time,
                             "robots_in_goal": msg.robots_in_goal, "failures": msg.failures,
                             "working": msg.working, "running": msg.running}
        if self.foxglove is not None:
            self.foxglove.log_json("status", self.state.status)

    def _on_tracks(self, msg: String) -> None:
        try:
            self.state.update_tracks(msg.data)
        except BadInput as error:
            self._complain("/tracker/tracks", error)
            return
        if self.foxglove is not None:
            self.foxglove.log_json("tracks", self.state.tracks)

    def _on_image(self, msg: Image) -> None:
        if self.foxglove is None:
            return
        try:
            ok, jpeg = cv2.imencode(".jpg", image_from_msg(msg), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        except (ValueError, cv2.error) as error:
            self._complain(IMAGE_TOPIC, error)
            return
        if ok:
            self.foxglove.log_jpeg(jpeg.tobytes(), stamp_ns(msg.header.stamp), msg.header.frame_id)

    # ------------------------------------------------------------------ outputs
    def _tick(self) -> None:
        """Publish the robots' markers and the Foxglove scene; follow the camera channel's subscribers."""
        ns = self.state.stamp_ns or self.get_clock().now().nanoseconds
        self.robots_pub.publish(robot_markers(self.state, self.radius, to_stamp(ns)))
        if self.foxglove is None:
            return
        arena = self.arena if self.ticks % self.arena_every == 0 else None
        self.ticks += 1
        self.foxglove.log_scene(arena, self.state, self.radius, ns)
        wanted = self.foxglove.camera_wanted()
        if wanted and self.image_sub is None:
            self.image_sub = self.create_subscription(Image, IMAGE_TOPIC, self._on_image, SENSOR,
                                                      event_callbacks=QUIET_SUB)
        elif not wanted and self.image_sub is not None:
            self.destroy_subscription(self.image_sub)
            self.image_sub = None

    def destroy_node(self) -> None:
        """Stop the Foxglove server, then destroy the node."""
        if self.foxglove is not None:
            self.foxglove.stop()
            self.foxglove = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the lab view until shutdown; exit status 2 on a bad parameter, world, model or Foxglove port."""
    return run_node("lab_view", lambda: LabViewNode(), args)


if __name__ == "__main__":
    sys.exit(main())
