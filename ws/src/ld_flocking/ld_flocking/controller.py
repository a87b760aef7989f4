"""One robot's LD controller state, the part an LD node keeps between sensory cycles.

The robot constants it needs are duck-typed (any object with ``ir_angles`` (rad), ``ir_trigger``
(m), ``avoid_speed`` and ``max_wheel_speed`` (m/s), and optionally ``avoid_hold_spin``, default
True), so this package does not depend on the simulator's robot-model loader.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .law import CONTROLLERS, FRONT_SECTOR, ld_step, odometry_delta


class RobotController:
    """One robot's LD controller state (what an LD node keeps): CoM_prev, the previous pose and the
    previous cycle's avoidance spin direction."""

    def __init__(self, robot: Any, controller: str = "ld") -> None:
        angles = np.asarray(robot.ir_angles, dtype=np.float64)
        self.robot = robot
        self.ir_left = angles > 0.0
        self.ir_front = np.abs(angles) < FRONT_SECTOR
        self.controller = CONTROLLERS[controller]
        self.hold_spin = bool(getattr(robot, "avoid_hold_spin", True))
        self.reset()

    def reset(self) -> None:
        self.has_prev = False
        self.com = (0.0, 0.0)
        self.prev_pose: tuple[float, float, float] | None = None
        self.spin = 0.0

    def command(self, params: np.ndarray, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray,
                goal_x: float, goal_y: float, ir: np.ndarray, pose: tuple[float, float, float]) -> tuple[float, float]:
        """Wheel speeds (m/s) for one sensory cycle; pose is the odometry pose (x, y, heading)."""
        if self.prev_pose is None:
            self.prev_pose = pose
        dh, ex, ey = odometry_delta(*self.prev_pose, *pose)
        empty = np.zeros(max(len(ranges), 1))
        f64 = np.float64
        left, right, com_x, com_y, self.spin = ld_step(
            params, len(ranges), np.ascontiguousarray(ranges, dtype=f64), np.ascontiguousarray(bear_x, dtype=f64),
            np.ascontiguousarray(bear_y, dtype=f64), empty, empty, goal_x, goal_y, self.has_prev, self.com[0],
            self.com[1], dh, ex, ey, np.ascontiguousarray(ir, dtype=f64), self.ir_left, self.ir_front,
            self.robot.ir_trigger, self.robot.avoid_speed, self.robot.max_wheel_speed, self.controller, self.spin,
            self.hold_spin)
        self.com = (com_x, com_y)
        self.has_prev = True
        self.prev_pose = pose
        return left, right
