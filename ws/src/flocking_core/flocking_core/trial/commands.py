"""Every working robot's command of one cycle on the cell-list path (numba).

A robot's sensing, IR casts and controller update read the poses of the cycle and write only its
own state row and wheel speeds, so any range of robots can be run on its own. (Chunks of robots
run in parallel, one trial on two threads, gave identical results but were slower on the shared
2-core machine: the per-cycle thread launches cost more than they saved; docs/SCALE.md.)
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flocking_core.ld.controller import controller_update
from flocking_core.ld.law import CONTROLLER_BOIDS
from flocking_core.world.cell_sensing import cast_ir_cells, sense_neighbours_cells
from flocking_core.world.sensing import goal_vector


@njit(cache=True, error_model="numpy")
def cell_commands(lo: int, hi: int, px: np.ndarray, py: np.ndarray, heading: np.ndarray, cos_h: np.ndarray,
                  sin_h: np.ndarray, failed: np.ndarray, state: np.ndarray, params: np.ndarray, sensing: np.ndarray,
                  seed: int, step: int, start_s: np.ndarray, coords_s: np.ndarray, start_i: np.ndarray,
                  coords_i: np.ndarray, controller: int, goal: np.ndarray, robot: np.ndarray, ir_cos: np.ndarray,
                  ir_sin: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray, side: float, cylinders: np.ndarray,
                  boxes: np.ndarray, ir_grid: np.ndarray, left: np.ndarray, right: np.ndarray) -> None:
    """Wheel speeds (m/s) of robots lo..hi-1 into ``left``, ``right``; failed robots get 0.

    ``sensing`` = (neighbour limit, sensor range m, range noise m, bearing noise rad), ``goal`` =
    the goal point (m), ``robot`` = ``engine.robot_vector``; the grids are sorted at the poses.
    """
    n = px.shape[0]
    limit = int(sensing[0])
    size = max(limit, 1)
    order = np.zeros(size, dtype=np.int64)
    ranges, bear_x, bear_y = np.zeros(size), np.zeros(size), np.zeros(size)
    head_x, head_y = np.zeros(size), np.zeros(size)
    ir = np.empty(ir_cos.shape[0])
    visit = np.zeros((25, 2), dtype=np.int64)
    near = np.zeros(max(n, 1), dtype=np.int64)
    radius, ir_trigger = robot[0], robot[5]
    for i in range(lo, hi):
        if failed[i]:
            left[i] = 0.0
            right[i] = 0.0
            continue
        count = sense_neighbours_cells(i, px, py, cos_h, sin_h, sensing[1], limit, sensing[2], sensing[3], seed,
                                       step, 0.5 * sensing[1], start_s, coords_s, visit, order, ranges, bear_x, bear_y)
        if controller == CONTROLLER_BOIDS:
            for k in range(count):
                j = order[k]
                head_x[k] = cos_h[j] * cos_h[i] + sin_h[j] * sin_h[i]
                head_y[k] = sin_h[j] * cos_h[i] - cos_h[j] * sin_h[i]
        gx, gy = goal_vector(px[i], py[i], cos_h[i], sin_h[i], goal[0], goal[1])
        cast_ir_cells(i, px, py, cos_h, sin_h, radius, ir_cos, ir_sin, ir_trigger, robot[3], robot[4], side,
                      cylinders, boxes, ir_grid, 2.0 * radius + ir_trigger, start_i, coords_i, visit, near, ir)
        left[i], right[i] = controller_update(state, i, px[i], py[i], heading[i], params, count, ranges, bear_x,
                                              bear_y, head_x, head_y, gx, gy, ir, ir_left, ir_front, ir_trigger,
                                              robot[6], robot[2], controller, robot[7] != 0.0)
