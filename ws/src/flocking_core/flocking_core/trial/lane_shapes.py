"""The world and robot constants of the lane kernels in float32 (numba): obstacles, IR sensors, scalars.

``lane_shapes`` converts a block's ``WorldArrays``/``RobotArrays`` once, so that no lane loop mixes
float64 into its float32 arithmetic (``trial.lane_cycle``).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flocking_core.trial.records import RobotArrays, TaskRules, WorldArrays

# Entries of ``LaneShapes.consts`` (float32): robot radius, IR trigger/min/max range, avoidance and top
# wheel speeds, wheel base (m, m/s), arena side, goal centre (m), cycle (s).
(C_RADIUS, C_TRIGGER, C_IR_MIN, C_IR_MAX, C_AVOID, C_TOP, C_WHEEL_BASE, C_SIDE, C_GOAL_X, C_GOAL_Y,
 C_DT) = range(11)
CONSTS = 11


class LaneShapes(NamedTuple):
    """A world and robot model as the lane kernels read them (float32; grids and flags as in the records)."""

    consts: np.ndarray  # (CONSTS,) the ``C_*`` scalars
    ir_cos: np.ndarray  # (S,) cosine and sine of each IR mounting angle (robot frame)
    ir_sin: np.ndarray
    ir_left: np.ndarray  # (S,) bool: mounted on the left
    ir_front: np.ndarray  # (S,) bool: in the front sector
    hold_spin: bool
    cylinders: np.ndarray  # (c, 3): x, y, radius (m)
    boxes: np.ndarray  # (b, 6): ``geometry.segments_to_boxes``
    ir_grid: np.ndarray  # the records' proximity grids (obstacle bit masks)
    contact_grid: np.ndarray


@njit(cache=True, error_model="numpy")
def lane_shapes(world: WorldArrays, robot: RobotArrays, task: TaskRules) -> LaneShapes:
    """Return the float32 constants of one world, robot model and cycle ``task.dt``."""
    consts = np.empty(CONSTS, dtype=np.float32)
    consts[C_RADIUS], consts[C_TRIGGER] = robot.radius, robot.ir_trigger
    consts[C_IR_MIN], consts[C_IR_MAX] = robot.ir_min_range, robot.ir_max_range
    consts[C_AVOID], consts[C_TOP], consts[C_WHEEL_BASE] = robot.avoid_speed, robot.max_wheel_speed, robot.wheel_base
    consts[C_SIDE], consts[C_GOAL_X], consts[C_GOAL_Y] = world.side, world.goal_x, world.goal_y
    consts[C_DT] = task.dt
    return LaneShapes(consts, robot.ir_cos.astype(np.float32), robot.ir_sin.astype(np.float32), robot.ir_left,
                      robot.ir_front, robot.hold_spin, world.cylinders.astype(np.float32),
                      world.boxes.astype(np.float32), world.ir_grid, world.contact_grid)
