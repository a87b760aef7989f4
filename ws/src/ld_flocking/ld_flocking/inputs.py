"""The LD node's sensing inputs: checked on arrival, subscribed with a QoS fit for a lossy link.

Every sensing message is parsed into the values the controller takes, or refused with the reason
(``InputError``): a NaN or infinite value anywhere, a negative range, or arrays whose lengths do not
agree. A refused message is not stored and not acted on; ``RefusalLog`` counts refusals and logs at
most one line per ``REFUSAL_LOG_PERIOD`` seconds, naming the topic and what was wrong.

``sensing_qos(max_age)`` is the range_bearing subscription profile: the project's sensor QoS (best
effort, keep last 1: a lost reading is never worth re-sending) requesting a deadline of ``max_age``
seconds, so a sensing publisher matches when it offers a deadline no longer than that. Its companions
(goal_bearing, ir, odom) use the plain sensor QoS: a deadline costs Fast DDS a timer restart per
message, and range_bearing alone paces a robot's cycle.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from rclpy.duration import Duration
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.qos import HistoryPolicy, QoSPolicyKind, QoSProfile

from flocking_interfaces.msg import GoalBearing, IrReadings, Odometry2D, RangeBearingArray
from flocking_ros.adapter import SENSOR
from flocking_ros.throttle import LOG_PERIOD, RateLimitedLog

REFUSAL_LOG_PERIOD = LOG_PERIOD  # s (steady clock): at most one line about refused inputs per period and node


class InputError(ValueError):
    """A sensing message with a value the controller must not act on; the message says what."""


def _array(values: Any, field: str, non_negative: bool = False) -> np.ndarray:
    """Return a float64[] message field as an array, refusing non-finite (and, if asked, negative) values."""
    if not len(values):
        return np.zeros(0)
    array = np.frombuffer(values, dtype=np.float64)
    if not np.isfinite(array).all():
        raise InputError(f"non-finite value in {field}")
    if non_negative and min(array) < 0.0:
        raise InputError(f"negative value in {field}")
    return array


def _finite(value: float, field: str) -> float:
    """Return ``value`` if it is finite, else refuse it."""
    if not math.isfinite(value):
        raise InputError(f"non-finite {field} ({value})")
    return value


def parse_range_bearing(msg: RangeBearingArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (ranges m, bearing x, bearing y) of a RangeBearingArray; InputError if it is unfit.

    The bearing unit vectors are used as the message carries them, or computed from the angles
    when it carries angles only (empty ``bearing_x``/``bearing_y``).
    """
    ranges = _array(msg.range, "range", non_negative=True)
    n = len(ranges)
    if len(msg.bearing) != n:
        raise InputError(f"{n} ranges but {len(msg.bearing)} bearings")
    if len(msg.bearing_x) != len(msg.bearing_y) or len(msg.bearing_x) not in (0, n):
        raise InputError(f"{n} ranges but {len(msg.bearing_x)} bearing_x and {len(msg.bearing_y)} bearing_y")
    bearing = _array(msg.bearing, "bearing")
    if len(msg.bearing_x):
        return ranges, _array(msg.bearing_x, "bearing_x"), _array(msg.bearing_y, "bearing_y")
    return ranges, np.cos(bearing), np.sin(bearing)


def parse_goal(msg: GoalBearing) -> tuple[float, float]:
    """Return the goal direction (x, y) in the robot frame of a GoalBearing; InputError if it is unfit."""
    bearing = _finite(msg.bearing, "bearing")
    x, y = _finite(msg.x, "x"), _finite(msg.y, "y")
    return (x, y) if msg.has_vector else (math.cos(bearing), math.sin(bearing))


def parse_ir(msg: IrReadings, sensors: int) -> np.ndarray:
    """Return the IR ranges (m) of an IrReadings from a robot with ``sensors`` sensors; InputError if unfit."""
    ranges = _array(msg.range, "range", non_negative=True)
    if len(ranges) != sensors:
        raise InputError(f"{len(ranges)} IR ranges, the robot model has {sensors} sensors")
    if len(msg.angle) not in (0, sensors):
        raise InputError(f"{sensors} IR ranges but {len(msg.angle)} angles")
    _array(msg.angle, "angle")
    _finite(msg.min_range, "min_range")
    _finite(msg.max_range, "max_range")
    return ranges


def parse_odom(msg: Odometry2D) -> tuple[float, float, float]:
    """Return the odometry pose (x m, y m, heading rad) of an Odometry2D; InputError if it is unfit."""
    return _finite(msg.x, "x"), _finite(msg.y, "y"), _finite(msg.heading, "heading")


class RefusalLog(RateLimitedLog):
    """Count refused inputs and report them, at most one line per period."""

    def __init__(self, log: Callable[[str], None], period: float = REFUSAL_LOG_PERIOD) -> None:
        super().__init__(log, period)
        self.refused = 0  # inputs refused since the node started

    def refuse(self, topic: str, reason: str) -> None:
        """Count one refused message on ``topic`` and log why (rate-limited)."""
        self.refused += 1
        self.emit(f"refused a message on {topic}: {reason}; not stored, not acted on")


def sensing_qos(max_age: float) -> QoSProfile:
    """Return the sensing subscription profile: SENSOR (best effort), keep last 1, requested deadline ``max_age`` s."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=SENSOR.reliability,
                      durability=SENSOR.durability, deadline=Duration(nanoseconds=int(round(max_age * 1e9))))


def incompatible_qos_events(log: Callable[[str], None], topic: str, max_age: float) -> SubscriptionEventCallbacks:
    """Event callbacks that log (through ``log``) when a publisher of ``topic`` cannot match our QoS.

    Only this event: every event handler is a waitable that the rclpy executor waits on.
    """
    def on_incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
        try:
            policy = QoSPolicyKind(info.last_policy_kind).name
        except ValueError:
            policy = str(info.last_policy_kind)
        log(f"a publisher of {topic} has an incompatible QoS (policy {policy}): no sensing from it will arrive. "
            f"This node requests best effort and a deadline of {max_age} s (max_sensing_age); "
            f"a sensing publisher must offer a deadline of at most that")

    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible, use_default_callbacks=False)
