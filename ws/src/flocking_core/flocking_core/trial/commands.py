"""Every working robot's command of one cycle on the cell-list path (numba).

A robot's sensing, IR casts and controller update read the poses of the cycle and write only its
own state row and wheel speeds, so any range of robots can be run on its own: ``cell_commands_parallel``
runs blocks of robots on the numba threads, one trial on several cores, with identical results. It pays
for big swarms only: a parallel launch a cycle costs tens of microseconds (``kernel.ROBOT_BLOCK_ROBOTS``).
The per-robot code after the sensing is also in ``kernel.simulate_trial``'s direct loop: an inlined
helper shared by both, taking arrays or records, made the engine 20-40 % slower (numba reference-counts
every array argument of an inlined call in the robot loop), so each loop keeps its own copy.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from flocking_core.ld.controller import controller_update
from flocking_core.ld.law import CONTROLLER_BOIDS
from flocking_core.trial.records import RobotArrays, Sensing, SortedGrids, Swarm, WorldArrays
from flocking_core.world.cell_sensing import cast_ir_cells, sense_neighbours_cells
from flocking_core.world.sensing import goal_vector


@njit(cache=True, error_model="numpy")
def cell_commands(lo: int, hi: int, swarm: Swarm, params: np.ndarray, controller: int, sensing: Sensing, seed: int,
                  step: int, grids: SortedGrids, world: WorldArrays, robot: RobotArrays) -> None:
    """Wheel speeds (m/s) of robots lo..hi-1 into ``swarm.left``, ``swarm.right``; failed robots get 0.

    The grids are sorted at the poses of the cycle.
    """
    # The records' fields as locals, once: the robot loop reads no record.
    px, py, heading, cos_h, sin_h = swarm.px, swarm.py, swarm.heading, swarm.cos_h, swarm.sin_h
    failed, state, left, right = swarm.failed, swarm.state, swarm.left, swarm.right
    limit, sense_range, range_noise, bearing_noise = (sensing.limit, sensing.sense_range, sensing.range_noise,
                                                      sensing.bearing_noise)
    start_s, coords_s, start_i, coords_i = grids.start_s, grids.coords_s, grids.start_i, grids.coords_i
    side, cylinders, boxes, ir_grid = world.side, world.cylinders, world.boxes, world.ir_grid
    goal_x, goal_y = world.goal_x, world.goal_y
    radius, ir_trigger, ir_min, ir_max = robot.radius, robot.ir_trigger, robot.ir_min_range, robot.ir_max_range
    avoid_speed, max_wheel, hold_spin = robot.avoid_speed, robot.max_wheel_speed, robot.hold_spin
    ir_cos, ir_sin, ir_left, ir_front = robot.ir_cos, robot.ir_sin, robot.ir_left, robot.ir_front
    n = px.shape[0]
    size = max(limit, 1)
    order = np.zeros(size, dtype=np.int64)
    ranges, bear_x, bear_y = np.zeros(size), np.zeros(size), np.zeros(size)
    head_x, head_y = np.zeros(size), np.zeros(size)
    ir = np.empty(ir_cos.shape[0])
    visit = np.zeros((25, 2), dtype=np.int64)
    near = np.empty(max(n, 1), dtype=np.int64)
    for i in range(lo, hi):
        if failed[i]:
            left[i] = 0.0
            right[i] = 0.0
            continue
        count = sense_neighbours_cells(i, px, py, cos_h, sin_h, sense_range, limit, range_noise, bearing_noise, seed,
                                       step, 0.5 * sense_range, start_s, coords_s, visit, order, ranges, bear_x, bear_y)
        if controller == CONTROLLER_BOIDS:
            for k in range(count):
                j = order[k]
                head_x[k] = cos_h[j] * cos_h[i] + sin_h[j] * sin_h[i]
                head_y[k] = sin_h[j] * cos_h[i] - cos_h[j] * sin_h[i]
        gx, gy = goal_vector(px[i], py[i], cos_h[i], sin_h[i], goal_x, goal_y)
        cast_ir_cells(i, px, py, cos_h, sin_h, radius, ir_cos, ir_sin, ir_trigger, ir_min, ir_max, side,
                      cylinders, boxes, ir_grid, 2.0 * radius + ir_trigger, start_i, coords_i, visit, near, ir)
        left[i], right[i] = controller_update(state, i, px[i], py[i], heading[i], params, count, ranges, bear_x,
                                              bear_y, head_x, head_y, gx, gy, ir, ir_left, ir_front, ir_trigger,
                                              avoid_speed, max_wheel, controller, hold_spin)


@njit(parallel=True, cache=True, error_model="numpy")
def cell_commands_parallel(blocks: int, swarm: Swarm, params: np.ndarray, controller: int, sensing: Sensing, seed: int,
                           step: int, grids: SortedGrids, world: WorldArrays, robot: RobotArrays) -> None:
    """``cell_commands`` of every robot, in ``blocks`` blocks of consecutive robots run in parallel (prange)."""
    n = swarm.px.shape[0]
    for b in prange(blocks):
        cell_commands(b * n // blocks, (b + 1) * n // blocks, swarm, params, controller, sensing, seed, step, grids,
                      world, robot)
