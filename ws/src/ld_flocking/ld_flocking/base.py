"""The robot's base as the LD node commands it: actuator limits, then one of two conventions.

Every command goes through ``flocking_core.ld.actuation.limit_wheels`` against the robot model's
``max_wheel_speed`` (a clipped or non-finite command is counted in ``clamped``), then out as

- ``wheels``: ``flocking_interfaces/WheelSpeeds`` on ``cmd_wheels`` (reliable), stamped with the
  sensing cycle it answers, or
- ``twist``: ``geometry_msgs/Twist`` on ``cmd_vel`` (reliable, depth 10), linear.x and angular.z from
  ``actuation.wheels_to_twist`` and zero lateral speed (linear.y), which differential and holonomic
  bases accept. A Twist carries no stamp.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from flocking_core.ld.actuation import BASES, limit_wheels, wheels_to_twist
from flocking_interfaces.msg import WheelSpeeds
from flocking_ros.adapter import QUIET_PUB, RELIABLE

TWIST_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # cmd_vel, as ROS bases subscribe


def base_kind(requested: str, model: Any) -> str:
    """Return the base convention to use: ``requested`` (wheels | twist), or the robot model's when empty."""
    kind = requested or model.base
    if kind not in BASES:
        raise ValueError(f"base must be one of {', '.join(BASES)} (or '' for the robot model's), got '{requested}'")
    return str(kind)


class Base:
    """Command one robot's base (``kind`` wheels | twist) of robot ``model`` from ``node``."""

    def __init__(self, node: Node, kind: str, model: Any, frame_id: str) -> None:
        self.kind = kind
        self.max_wheel_speed = float(model.max_wheel_speed)
        self.wheel_base = float(model.wheel_base)
        self.sent = 0  # commands sent since the node started
        self.clamped = 0  # of which clipped to the wheel limits or replaced by zero (non-finite)
        self.last = (0.0, 0.0)  # the last wheel speeds sent (m/s), after the limits
        self._wheels = WheelSpeeds()
        self._wheels.header.frame_id = frame_id
        self._twist = Twist()
        if kind == "twist":
            self.publisher = node.create_publisher(Twist, "cmd_vel", TWIST_QOS, event_callbacks=QUIET_PUB)
        else:
            self.publisher = node.create_publisher(WheelSpeeds, "cmd_wheels", RELIABLE, event_callbacks=QUIET_PUB)

    def send(self, left: float, right: float, stamp: Time) -> None:
        """Send wheel speeds (m/s) answering the sensing cycle stamped ``stamp``, within the robot's limits."""
        limit = self.max_wheel_speed
        if not (-limit <= left <= limit and -limit <= right <= limit):  # beyond the limits, or NaN
            safe, _, _ = limit_wheels(np.array((left, right)), limit)
            self.clamped += 1
            left, right = float(safe[0]), float(safe[1])
        self.last = (left, right)
        self.sent += 1
        if self.kind == "twist":
            linear, angular = wheels_to_twist(left, right, self.wheel_base)
            twist = self._twist
            twist.linear.x = float(linear)
            twist.linear.y = 0.0
            twist.angular.z = float(angular)
            self.publisher.publish(twist)
        else:
            wheels = self._wheels
            wheels.header.stamp = stamp
            wheels.left = left
            wheels.right = right
            self.publisher.publish(wheels)

    def stop(self, stamp: Time) -> None:
        """Command zero speed (stamped ``stamp`` where the convention has a stamp)."""
        self.send(0.0, 0.0, stamp)

    def flush(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until every matched subscriber acknowledged what was sent; True if all did."""
        return bool(self.publisher.wait_for_all_acked(Duration(nanoseconds=int(max(timeout, 0.0) * 1e9))))
