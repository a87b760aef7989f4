"""One trial of the batch engine, cycle by cycle: the numba kernel that ``BatchEngine`` runs.

Each cycle is ``flocking_core.trial.loop``'s rules, every working robot's sensing and
``flocking_core.ld.controller.controller_update``, the motion and the contacts, over the direct
(n, n) loops or over cell lists (``flocking_core.world.cells``), with identical results.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.ld.controller import STATE_SIZE, controller_update
from flocking_core.ld.law import CONTROLLER_BOIDS, I_M, I_N
from flocking_core.trial.commands import cell_commands, cell_commands_parallel
from flocking_core.trial.loop import (
    R_REMAINING,
    R_START_REMAINING,
    begin_cycle,
    begin_cycle_points,
    end_cycle,
    mark_start,
    remaining_distance,
    score_trial,
    trial_over,
)
from flocking_core.trial.records import (
    RobotArrays,
    Sensing,
    SortedGrids,
    Swarm,
    TaskRules,
    TrialInputs,
    TrialOutputs,
    WorldArrays,
)
from flocking_core.world.cell_contacts import drive_step_cells
from flocking_core.world.cells import new_sorted_cells, sort_cells
from flocking_core.world.kinematics import drive_step
from flocking_core.world.sensing import SENSOR_RANGE, cast_ir, goal_vector, pairwise_d2, sense_neighbours
from flocking_core.world.start import START_CLEARANCE, sample_start_poses

ROBOT_BLOCK_ROBOTS = 2000  # robots from which one trial's commands may run in parallel blocks (docs/SCALE.md)


@njit(cache=True, error_model="numpy")
def simulate_trial(trials: TrialInputs, k: int, world: WorldArrays, robot: RobotArrays, task: TaskRules, cells: bool,
                   spread_pairs: int, robot_blocks: int, out: TrialOutputs) -> None:
    """Run trial ``k`` of a batch to its end; writes its result row, per-robot step indices and path lengths.

    Each cycle is ``flocking_core.trial.loop.begin_cycle``, every working robot's sensing and
    ``controller_update``, the motion, and ``end_cycle``. A numba kernel longer than a plain
    function, for speed: every array is allocated once, before the loop, and the per-robot loop
    stays in this function, because a function that passes arrays on to other functions
    (``sense_neighbours``, ``cast_ir``, ...) makes numba reference-count its array arguments at
    every call (measured: a few per cent of the engine's speed each). The rules it calls are
    inlined (``inline="always"``) for the same reason.
    With ``cells`` the neighbour search, the
    IR casts, the contacts and the spread run over cell lists (``flocking_core.world.cells``):
    identical results, O(n) memory. ``spread_pairs`` > 0 estimates the spread I of a cycle from
    that many random pairs once there are more working pairs (changes I and C; 0: exact, default).
    ``robot_blocks`` > 1 (cell path only, never inside a parallel loop) runs each cycle's commands in
    that many blocks on the numba threads (``commands.cell_commands_parallel``): identical results.
    """
    params = trials.params[k]
    theta, seed, max_steps, controller = trials.theta[k], trials.seeds[k], trials.max_steps[k], trials.controller[k]
    range_noise, bearing_noise = trials.range_noise[k], trials.bearing_noise[k]
    slot = trials.record_slot[k]
    record = slot >= 0
    trajectory = out.trajectories[max(slot, 0)]
    result, fail_step, goal_step, path = out.results[k], out.fail_step[k], out.goal_step[k], out.path[k]
    # The records' fields as locals, once: the loops read no record (a field read there costs reference counts).
    n, side, goal_area, goal_x, goal_y = world.robots, world.side, world.goal_area, world.goal_x, world.goal_y
    cylinders, boxes, ir_grid, contact_grid = world.cylinders, world.boxes, world.ir_grid, world.contact_grid
    radius, wheel_base, max_wheel, ir_min, ir_max = (robot.radius, robot.wheel_base, robot.max_wheel_speed,
                                                     robot.ir_min_range, robot.ir_max_range)
    ir_trigger, avoid_speed, hold_spin = robot.ir_trigger, robot.avoid_speed, robot.hold_spin
    ir_cos, ir_sin, ir_left, ir_front = robot.ir_cos, robot.ir_sin, robot.ir_left, robot.ir_front
    dt, period_steps, failure_cap, goal_count = task.dt, task.period_steps, task.failure_cap, task.goal_count
    px = np.empty(n)
    py = np.empty(n)
    heading = np.empty(n)
    if not sample_start_poses(seed, world.start_area, n, radius, START_CLEARANCE, px, py, heading):
        result[:] = np.nan
        return
    state = np.zeros((n, STATE_SIZE))
    failed = np.zeros(n, dtype=np.bool_)
    movable = np.ones(n, dtype=np.bool_)
    entered = np.zeros(n, dtype=np.bool_)
    before_x, before_y, cos_h, sin_h = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    left, right = np.zeros(n), np.zeros(n)
    swarm = Swarm(px, py, heading, cos_h, sin_h, failed, state, left, right)
    d2 = np.empty((1, 1) if cells else (n, n))
    m = n if cells else 1
    start_s, coords_s, key = new_sorted_cells(m)  # the grid of the range/bearing sensing
    start_i, coords_i, key = new_sorted_cells(m)  # the grid of the IR casts
    grids = SortedGrids(start_s, coords_s, start_i, coords_i)
    snap = np.zeros((2, m))  # poses of the contact rounds' pair listings
    working = np.zeros(n, dtype=np.int64)
    pushed = np.zeros(m, dtype=np.bool_)
    order = np.zeros(max(n, 1), dtype=np.int64)
    ranges = np.zeros(max(n, 1))
    bear_x = np.zeros(max(n, 1))
    bear_y = np.zeros(max(n, 1))
    head_x = np.zeros(max(n, 1))
    head_y = np.zeros(max(n, 1))
    ir = np.empty(ir_cos.shape[0])
    noisy = range_noise > 0.0 or bearing_noise > 0.0
    limit = n if (noisy or controller == CONTROLLER_BOIDS) else int(params[I_N])
    sense_range = SENSOR_RANGE if noisy else params[I_M]
    sensing = Sensing(limit, sense_range, range_noise, bearing_noise)
    ir_side = 2.0 * radius + ir_trigger
    fail_step[:] = -1
    goal_step[:] = -1
    path[:] = 0.0
    failures = 0
    spread_sum = 0.0
    step = 0
    n_entered = mark_start(px, py, goal_area, entered, goal_step)
    start_remaining = remaining_distance(px, py, goal_area, entered, failed, goal_count)
    while not trial_over(step, max_steps, n_entered, goal_count):
        if record:
            _record(trajectory, step, px, py, heading)
        if cells or spread_pairs > 0:
            new, spread = begin_cycle_points(seed, step, period_steps, theta, failure_cap, px, py, failed, fail_step,
                                             spread_pairs, working)
            if cells:
                sort_cells(px, py, 0.5 * sense_range, start_s, coords_s, key)
                sort_cells(px, py, ir_side, start_i, coords_i, key)
            else:
                pairwise_d2(px, py, d2)
        else:
            new, spread = begin_cycle(seed, step, period_steps, theta, failure_cap, px, py, failed, fail_step, d2)
        failures += new
        spread_sum += spread
        for i in range(n):
            movable[i] = not failed[i]
            before_x[i] = px[i]
            before_y[i] = py[i]
            cos_h[i] = math.cos(heading[i])
            sin_h[i] = math.sin(heading[i])
        if cells and robot_blocks > 1:
            cell_commands_parallel(robot_blocks, swarm, params, controller, sensing, seed, step, grids, world, robot)
        elif cells:
            cell_commands(0, n, swarm, params, controller, sensing, seed, step, grids, world, robot)
        for i in range(0 if cells else n):
            if failed[i]:
                left[i] = 0.0
                right[i] = 0.0
                continue
            count = sense_neighbours(i, px, py, cos_h, sin_h, d2, sense_range, limit, range_noise,
                                     bearing_noise, seed, step, order, ranges, bear_x, bear_y)
            if controller == CONTROLLER_BOIDS:
                for k in range(count):
                    j = order[k]
                    head_x[k] = cos_h[j] * cos_h[i] + sin_h[j] * sin_h[i]
                    head_y[k] = sin_h[j] * cos_h[i] - cos_h[j] * sin_h[i]
            gx, gy = goal_vector(px[i], py[i], cos_h[i], sin_h[i], goal_x, goal_y)
            cast_ir(i, px, py, cos_h, sin_h, d2, radius, ir_cos, ir_sin, ir_trigger, ir_min, ir_max,
                    side, cylinders, boxes, ir_grid, ir)
            left[i], right[i] = controller_update(state, i, px[i], py[i], heading[i], params, count, ranges, bear_x,
                                                  bear_y, head_x, head_y, gx, gy, ir, ir_left, ir_front, ir_trigger,
                                                  avoid_speed, max_wheel, controller, hold_spin)
        if cells:
            drive_step_cells(px, py, heading, left, right, movable, wheel_base, radius, side, cylinders, boxes,
                             contact_grid, dt, start_i, coords_i, key, snap, pushed)
        else:
            drive_step(px, py, heading, left, right, movable, wheel_base, radius, side, cylinders, boxes,
                       contact_grid, dt)
        step += 1
        n_entered += end_cycle(step, before_x, before_y, px, py, failed, goal_area, path, entered, goal_step)
    if record:
        _record(trajectory, step, px, py, heading)
    score_trial(step, dt, spread_sum, path, entered, goal_count, task.weights, failures, result)
    result[R_REMAINING] = remaining_distance(px, py, goal_area, entered, failed, goal_count)
    result[R_START_REMAINING] = start_remaining


@njit(cache=True, error_model="numpy")
def _record(trajectory: np.ndarray, step: int, px: np.ndarray, py: np.ndarray, heading: np.ndarray) -> None:
    """Store the poses (x, y, heading) of every robot as ``trajectory[step]``."""
    for i in range(px.shape[0]):
        trajectory[step, i, 0] = px[i]
        trajectory[step, i, 1] = py[i]
        trajectory[step, i, 2] = heading[i]
