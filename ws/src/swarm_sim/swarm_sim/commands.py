"""The simulator's actuator limits: every wheel command goes through here before it drives a robot.

A command (WheelSpeeds on ``cmd_wheels``, or a Twist on ``cmd_vel`` for a twist base, converted with
``flocking_core.ld.actuation.twist_to_wheels``) is checked by ``actuation.limit_wheels`` against the
robot model's ``max_wheel_speed``:

- a command with a NaN or infinite speed is **ignored** and counted as rejected: in real time the
  robot keeps its previous command (and the watchdog zeroes it when no good command comes for
  ``watchdog_timeout``); in lockstep it is not the robot's answer, so the simulator keeps waiting
  for a good one (re-send, then watchdog stop, as for a silent robot);
- a finite command beyond the limit is applied clipped to [-max, max] and counted as clamped.

Only commands the simulator would take are checked and counted (in lockstep, those stamped for the
current cycle of a robot it awaits). The counts are per robot since the trial started and go out
in every ``SimCycle`` (``clamped_commands``, ``rejected_commands``). A warning naming the robot and
the bad value is logged at most once per ``WARN_PERIOD`` wall seconds (with the number held back).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from flocking_core.ld.actuation import limit_wheels, twist_to_wheels
from flocking_ros.throttle import LOG_PERIOD, RateLimitedLog

WARN_PERIOD = LOG_PERIOD  # s (wall): at most one warning line about bad commands per period


class CommandGate:
    """Actuator limits and the per-robot counts of clamped and rejected commands."""

    def __init__(self, robots: int, robot_model: Any, logger: Any) -> None:
        self.max_wheel_speed = float(robot_model.max_wheel_speed)  # m/s
        self.wheel_base = float(robot_model.wheel_base)  # m
        self.warnings = RateLimitedLog(logger.warning, WARN_PERIOD)
        self.clamped = np.zeros(robots, dtype=np.uint32)
        self.rejected = np.zeros(robots, dtype=np.uint32)

    def start_trial(self) -> None:
        """Reset the counts: they are per trial."""
        self.clamped[:] = 0
        self.rejected[:] = 0

    def wheels(self, robot: int, left: float, right: float) -> np.ndarray | None:
        """Return the wheel speeds (2,) m/s to apply for ``robot``'s command, or None to ignore it."""
        limit = self.max_wheel_speed
        if -limit <= left <= limit and -limit <= right <= limit:  # within the limits (NaN is not): as sent
            return np.array((left, right), dtype=np.float64)
        safe, clamped, rejected = limit_wheels(np.array([left, right], dtype=np.float64), self.max_wheel_speed)
        if rejected:
            self.rejected[robot] += 1
            self.warnings.emit(f"robot {robot}: wheel command ({left}, {right}) m/s is not finite: ignored")
            return None
        if clamped:
            self.clamped[robot] += 1
            self.warnings.emit(f"robot {robot}: wheel command ({left}, {right}) m/s exceeds the limit "
                       f"{self.max_wheel_speed} m/s: clipped")
        return safe

    def twist(self, robot: int, linear: float, angular: float) -> np.ndarray | None:
        """Return the wheel speeds (2,) m/s for ``robot``'s twist (m/s, rad/s), or None to ignore it."""
        if not (np.isfinite(linear) and np.isfinite(angular)):
            self.rejected[robot] += 1
            self.warnings.emit(f"robot {robot}: twist command (linear {linear} m/s, angular {angular} rad/s) "
                       "is not finite: ignored")
            return None
        left, right = twist_to_wheels(linear, angular, self.wheel_base)
        return self.wheels(robot, float(left), float(right))
