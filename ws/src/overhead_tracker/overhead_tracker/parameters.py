"""The tracker node's ROS parameters (descriptions and ranges) and the tracker configuration they give."""
from __future__ import annotations

import dataclasses
from typing import Any, Protocol

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from flocking_core.vision.detect import PositionConfig
from flocking_core.vision.track import HEADING_SOURCES, TrackerConfig
from flocking_ros.adapter import float_range, int_range, text


class ParameterSink(Protocol):
    """What ``declare_parameters`` needs of a node: a node, or a ``ParameterTable`` that lists them."""

    def declare_parameter(self, name: str, value: Any, descriptor: ParameterDescriptor) -> Any:
        """Declare parameter ``name`` with default ``value``."""


def declare_parameters(node: ParameterSink) -> None:
    """Declare the tracker's parameters on ``node`` (all read at start-up)."""
    node.declare_parameter("world", "obs1", text("world name or YAML path (obstacles for IR, goal)", read_only=True))
    node.declare_parameter("robots", 0, int_range("robots tracked (0 = the world's count)", 0, 200, read_only=True))
    node.declare_parameter("robot_model", "moorebot", text("robot model name or YAML path", read_only=True))
    node.declare_parameter("marker_mode", "position", text("position (identical discs) or aruco (id k on robot k)",
                                                           read_only=True))
    node.declare_parameter("aruco_dictionary", "DICT_4X4_50", text("OpenCV ArUco dictionary", read_only=True))
    node.declare_parameter("marker_height", 0.0, float_range("height of the markers above the floor (m)", 0.0, 2.0,
                                                             read_only=True))
    node.declare_parameter("calibration", "", text(
        "calibration YAML (camera_info layout + floor_homography); required, the node refuses frames without it",
        read_only=True))
    node.declare_parameter("source", "", text(
        "'' = subscribe to /camera/image_raw + /camera/camera_info; else a cv2.VideoCapture device index, file or URL",
        read_only=True))
    node.declare_parameter("rate", 0.0, float_range(
        "VideoCapture source: 0 = the source's own frame rate (a file plays at its fps with its timestamps); "
        "> 0 asks a device for this rate, or plays a file at it", 0.0, 240.0, read_only=True))
    node.declare_parameter("at_end", "stop", text(
        "VideoCapture file at its end: stop (say so once, diagnostics STALE) or loop (play it again)", read_only=True))
    node.declare_parameter("init_topic", "/sim/poses", text(
        "PoseArray of start poses: a jump of any robot by more than reinit_jump re-initialises the tracks; '' = none",
        read_only=True))
    node.declare_parameter("reinit_jump", 0.2, float_range("jump (m) in init_topic's poses that means a new trial",
                                                           0.0, 100.0, read_only=True))
    node.declare_parameter("reliable_frames", False, ParameterDescriptor(description=(
        "subscribe to the frames reliable (only a reliable camera publisher then matches; every frame arrives "
        "whole) instead of best effort (matches any camera driver; a frame that loses a fragment is lost)"),
        read_only=True))
    node.declare_parameter("sensing_gate", "go", text(
        "go: a frame's sensing goes out when the trial manager's /sim/go for its stamp comes (trials only); "
        "always: every tracked frame (no trial manager)", read_only=True))
    node.declare_parameter("camera_timeout", 1.0, float_range("no frame for this long (s) is a diagnostics error",
                                                              0.01, 600.0))
    node.declare_parameter("gate_m", 0.15, float_range("assignment gate (m)", 0.001, 10.0, read_only=True))
    node.declare_parameter("coast_s", 0.5, float_range("a track without detections coasts this long (s), then LOST",
                                                       0.0, 60.0, read_only=True))
    node.declare_parameter("max_speed", 0.5, float_range("robots' top speed (m/s)", 0.0, 10.0, read_only=True))
    node.declare_parameter("heading_from", "auto", text(f"heading source: {', '.join(HEADING_SOURCES)}",
                                                        read_only=True))
    node.declare_parameter("transport", "raw", text(
        "camera frames as image_transport names them: raw (/camera/image_raw, sensor_msgs/Image) or compressed "
        "(/camera/image_raw/compressed, sensor_msgs/CompressedImage JPEG or PNG)", read_only=True))
    node.declare_parameter("opencv_threads", 1, int_range(
        "OpenCV worker threads of the tracker process (0 = OpenCV's default, one "
        "per core): between calls idle workers spin, 20-25 % of a core at 30 fps for no gain in latency", 0, 64,
        read_only=True))
    declare_detector_parameters(node)


def tracker_config(node: Node) -> TrackerConfig:
    """Return the tracker configuration from ``node``'s parameters."""
    value = node.get_parameter
    return TrackerConfig(gate_m=float(value("gate_m").value), coast_s=float(value("coast_s").value),
                         max_speed=float(value("max_speed").value), heading_from=str(value("heading_from").value))


DETECTOR_PREFIX = "detector."  # ROS parameter detector.<field> = PositionConfig.<field> (position markers)


def declare_detector_parameters(node: ParameterSink) -> None:
    """Declare ``detector.<field>`` for every threshold of the position-marker detector (``PositionConfig``)."""
    for item in dataclasses.fields(PositionConfig):
        default = item.default
        about = str(item.metadata.get("description", f"position-marker detector threshold {item.name} "
                                                     "(flocking_core.vision.detect.PositionConfig; docs/TRACKER.md)"))
        low, high = item.metadata.get("range", (-1.0e6, 1.0e6))
        if isinstance(default, bool):
            descriptor = ParameterDescriptor(description=about, read_only=True)
        elif isinstance(default, int):
            descriptor = int_range(about, int(low), int(high), read_only=True)
        else:
            descriptor = float_range(about, low, high, read_only=True)
        node.declare_parameter(DETECTOR_PREFIX + item.name, default, descriptor)


def position_config(node: Node) -> PositionConfig:
    """Return the position-marker detector's thresholds from ``node``'s ``detector.*`` parameters."""
    values = {item.name: node.get_parameter(DETECTOR_PREFIX + item.name).value
              for item in dataclasses.fields(PositionConfig)}
    return PositionConfig(**values)
