"""One robot's LD controller update, the part an LD node keeps between sensory cycles.

``controller_update`` is the one implementation of a sensory cycle on the robot side: odometry
since the previous cycle, ``ld_step``, then the new CoM_prev, previous pose and avoidance spin. It
works on row ``i`` of a controller state array (one row per robot, columns ``S_*``), so the batch
engine runs it on the rows of all its robots and ``RobotController`` (an LD node) on a one-row array.

The robot constants ``RobotController`` needs are duck-typed (any object with ``ir_angles`` (rad),
``ir_trigger`` (m), ``avoid_speed`` and ``max_wheel_speed`` (m/s), and optionally
``avoid_hold_spin``, default True), so this package does not depend on the simulator's robot-model loader.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from .law import CONTROLLERS, FRONT_SECTOR, ld_step, odometry_delta

# Columns of a controller state row: the previous odometry pose (world frame, m, m, rad), CoM_prev
# (robot frame at the previous pose, m), whether there was a previous cycle (0 or 1) and the
# previous cycle's spin direction (+1, -1, or 0).
S_X, S_Y, S_H, S_COM_X, S_COM_Y, S_HAS_PREV, S_SPIN = range(7)
STATE_SIZE = 7


@njit(cache=True, error_model="numpy", inline="always")
def controller_update(state: np.ndarray, i: int, x: float, y: float, heading: float, params: np.ndarray,
                      count: int, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray,
                      head_x: np.ndarray, head_y: np.ndarray, goal_x: float, goal_y: float,
                      ir: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray, ir_trigger: float,
                      avoid_speed: float, max_wheel_speed: float, controller: int,
                      hold_spin: bool) -> tuple[float, float]:
    """One sensory cycle of robot ``i`` at odometry pose (x, y, heading): (left, right) in m/s.

    Updates ``state[i]``; the sensor arguments are those of ``ld_step``. Inlined, with ``ld_step``,
    into the batch engine's per-robot loop (a call would cost it reference counting of every array).
    """
    has_prev = state[i, S_HAS_PREV] != 0.0
    if not has_prev:
        state[i, S_X] = x
        state[i, S_Y] = y
        state[i, S_H] = heading
    dh, ex, ey = odometry_delta(state[i, S_X], state[i, S_Y], state[i, S_H], x, y, heading)
    left, right, com_x, com_y, spin = ld_step(
        params, count, ranges, bear_x, bear_y, head_x, head_y, goal_x, goal_y, has_prev, state[i, S_COM_X],
        state[i, S_COM_Y], dh, ex, ey, ir, ir_left, ir_front, ir_trigger, avoid_speed, max_wheel_speed,
        controller, state[i, S_SPIN], hold_spin)
    state[i, S_X] = x
    state[i, S_Y] = y
    state[i, S_H] = heading
    state[i, S_COM_X] = com_x
    state[i, S_COM_Y] = com_y
    state[i, S_HAS_PREV] = 1.0
    state[i, S_SPIN] = spin
    return left, right


class RobotController:
    """One robot's LD controller state (what an LD node keeps), as a one-row controller state array.

    The state is CoM_prev, the previous pose and the previous cycle's avoidance spin direction.
    """

    def __init__(self, robot: Any, controller: str = "ld") -> None:
        angles = np.asarray(robot.ir_angles, dtype=np.float64)
        self.robot = robot
        self.ir_left = angles > 0.0
        self.ir_front = np.abs(angles) < FRONT_SECTOR
        self.controller = CONTROLLERS[controller]
        self.hold_spin = bool(getattr(robot, "avoid_hold_spin", True))
        self.state = np.zeros((1, STATE_SIZE))

    def reset(self) -> None:
        """Forget the previous cycle (a new trial starts)."""
        self.state[:] = 0.0

    def command(self, params: np.ndarray, ranges: np.ndarray, bear_x: np.ndarray, bear_y: np.ndarray,
                goal_x: float, goal_y: float, ir: np.ndarray, pose: tuple[float, float, float]) -> tuple[float, float]:
        """Wheel speeds (m/s) for one sensory cycle; pose is the odometry pose (x, y, heading)."""
        f64 = np.float64
        empty = np.zeros(max(len(ranges), 1))
        return controller_update(
            self.state, 0, float(pose[0]), float(pose[1]), float(pose[2]), params, len(ranges),
            np.ascontiguousarray(ranges, dtype=f64), np.ascontiguousarray(bear_x, dtype=f64),
            np.ascontiguousarray(bear_y, dtype=f64), empty, empty, float(goal_x), float(goal_y),
            np.ascontiguousarray(ir, dtype=f64), self.ir_left, self.ir_front, float(self.robot.ir_trigger),
            float(self.robot.avoid_speed), float(self.robot.max_wheel_speed), self.controller, self.hold_spin)
