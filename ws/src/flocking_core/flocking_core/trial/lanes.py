"""The lane engine: many trials of one world side by side, one per SIMD lane (numba, parallel over blocks).

``BatchEngine(..., exact=False)`` runs its trials here. A block is W lanes; each lane runs one
trial at a time, and when its trial ends (scored with ``loop.score_trial``) the lane takes the
block's next waiting trial, so lanes stay busy whatever the trials' lengths; once none waits and
half the lanes are idle, the block narrows to half its width (``MIN_LANES`` at least). Blocks run in
parallel (``prange``); block b takes trials b, b + B, b + 2B, ... of the batch. Each lane's
trial follows the exact kernel's rules (``trial.lane_cycle``); its random draws (start poses,
failures) are the exact kernel's, keyed by the trial's seed, and its arithmetic does not depend on
the lane, the block or the other trials: a result still depends only on its spec, but it is not
the exact engine's bit for bit (float32 lanes; see ``trial.lane_cycle``).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from flocking_core.ld.law import CONTROLLER_BOIDS, CONTROLLER_CENTRING, I_C, I_K0, I_K1, I_K2, I_M, I_N, I_P, I_V
from flocking_core.trial.lane_cycle import (
    F_BX,
    F_BY,
    F_H,
    F_X,
    F_Y,
    L_BOIDS,
    L_C,
    L_CENTRING,
    L_INV_N,
    L_K0,
    L_K1,
    L_K2,
    L_M,
    L_M2,
    L_N,
    L_P,
    L_V,
    LANE_FIELDS,
    ROB_FIELDS,
    SCRATCH_FIELDS,
    spread_and_distances,
)
from flocking_core.trial.lane_law import lane_commands
from flocking_core.trial.lane_motion import lane_drive, lane_end_cycle
from flocking_core.trial.lane_shapes import LaneShapes, lane_shapes
from flocking_core.trial.loop import R_REMAINING, R_START_REMAINING, mark_start, remaining_distance, score_trial
from flocking_core.trial.records import RobotArrays, TaskRules, TrialInputs, TrialOutputs, WorldArrays
from flocking_core.trial.task import draw_failures
from flocking_core.world.start import START_CLEARANCE, sample_start_poses

MIN_LANES = 32  # a block's tail narrows to this many lanes, no fewer (a narrower loop costs as much a cycle)


@njit(parallel=True, cache=True, error_model="numpy")
def run_lanes(trials: TrialInputs, world: WorldArrays, robot: RobotArrays, task: TaskRules, blocks: int, lanes: int,
              out: TrialOutputs) -> None:
    """Every trial of a batch on ``blocks`` blocks of ``lanes`` lanes, blocks in parallel; see the module doc.

    A block is narrower than ``lanes`` where its share of the batch needs fewer lanes (``block_width``).
    """
    lanes = block_width(trials.params.shape[0], blocks, lanes)
    for b in prange(blocks):
        run_block(trials, np.int64(b), blocks, world, robot, task, lanes, out)


@njit(cache=True, error_model="numpy")
def block_width(k: int, blocks: int, lanes: int) -> int:
    """Return the lanes a block of ``k`` trials on ``blocks`` blocks needs: its share rounded up to ``MIN_LANES``.

    At most ``lanes``; lanes of ``MIN_LANES`` or fewer are kept as they are.
    """
    if lanes <= MIN_LANES or k <= 0:
        return lanes
    per_block = -(-k // max(blocks, 1))
    return min(lanes, -(-per_block // MIN_LANES) * MIN_LANES)


@njit(cache=True, error_model="numpy")
def load_lane(trials: TrialInputs, k: int, w: int, world: WorldArrays, robot: RobotArrays, task: TaskRules,
              rob: np.ndarray, lane: np.ndarray, sums: np.ndarray, failed: np.ndarray, entered: np.ndarray,
              fail_step: np.ndarray, goal_step: np.ndarray, entered_count: np.ndarray,
              start_remaining: np.ndarray) -> bool:
    """Put trial ``k`` into lane ``w`` at its start poses; False (and a NaN result row) if its robots do not fit.

    ``sums`` (n + 2, W; float64): each robot's path (m), then the spread sum (m) and the failures.
    """
    n = world.robots
    px, py, heading = np.empty(n), np.empty(n), np.empty(n)
    if not sample_start_poses(trials.seeds[k], world.start_area, n, robot.radius, START_CLEARANCE, px, py, heading):
        return False
    rob[:, :, w] = 0.0
    sums[:, w] = 0.0
    rob[F_X, :, w] = px
    rob[F_Y, :, w] = py
    rob[F_H, :, w] = heading
    params = trials.params[k]
    lane[:, w] = 0.0
    lane[L_V, w], lane[L_N, w], lane[L_C, w], lane[L_M, w] = params[I_V], params[I_N], params[I_C], params[I_M]
    lane[L_INV_N, w] = 1.0 / params[I_N] if params[I_N] > 0.0 else 0.0
    lane[L_M2, w] = params[I_M] * params[I_M]
    lane[L_K0, w], lane[L_K1, w], lane[L_K2, w], lane[L_P, w] = params[I_K0], params[I_K1], params[I_K2], params[I_P]
    lane[L_BOIDS, w] = 1.0 if trials.controller[k] == CONTROLLER_BOIDS else 0.0
    lane[L_CENTRING, w] = 1.0 if trials.controller[k] == CONTROLLER_CENTRING else 0.0
    failed[:, w] = False
    entered[:, w] = False
    fail_step[:, w] = -1
    goal_step[:, w] = -1
    entered_count[w] = mark_start(px, py, world.goal_area, entered[:, w], goal_step[:, w])
    start_remaining[w] = remaining_distance(px, py, world.goal_area, entered[:, w], failed[:, w], task.goal_count)
    return True


@njit(cache=True, error_model="numpy")
def score_lane(k: int, w: int, step: int, rob: np.ndarray, sums: np.ndarray,
               failed: np.ndarray, entered: np.ndarray, fail_step: np.ndarray, goal_step: np.ndarray,
               task: TaskRules, world: WorldArrays, start_remaining: float, out: TrialOutputs) -> None:
    """Score lane ``w``'s trial ``k`` after ``step`` cycles into row k of the outputs."""
    n = rob.shape[1]
    path = sums[:n, w].copy()
    ent = entered[:, w].copy()
    score_trial(step, task.dt, sums[n, w], path, ent, task.goal_count, task.weights, int(sums[n + 1, w]),
                out.results[k])
    out.results[k, R_REMAINING] = remaining_distance(rob[F_X, :, w].astype(np.float64),
                                                     rob[F_Y, :, w].astype(np.float64), world.goal_area, ent,
                                                     failed[:, w].copy(), task.goal_count)
    out.results[k, R_START_REMAINING] = start_remaining
    out.fail_step[k] = fail_step[:, w]
    out.goal_step[k] = goal_step[:, w]
    out.path[k] = path


@njit(cache=True, error_model="numpy")
def next_trial(trials: TrialInputs, k: int, blocks: int, w: int, world: WorldArrays, robot: RobotArrays,
               task: TaskRules, rob: np.ndarray, lane: np.ndarray, sums: np.ndarray, failed: np.ndarray,
               entered: np.ndarray, fail_step: np.ndarray, goal_step: np.ndarray, counts: np.ndarray,
               remaining: np.ndarray, out: TrialOutputs) -> int:
    """Load the block's first trial from ``k`` on whose robots fit into lane ``w``; returns it, -1 for none left.

    Trials that do not fit get a NaN result row; a lane left without a trial has its robots failed (frozen).
    """
    while k < trials.params.shape[0]:
        if load_lane(trials, k, w, world, robot, task, rob, lane, sums, failed, entered, fail_step, goal_step,
                     counts, remaining):
            return k
        out.results[k, :] = np.nan
        k += blocks
    failed[:, w] = True
    return -1


@njit(cache=True, error_model="numpy")
def new_block(n: int, lanes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return a block's per-lane state for ``lanes`` idle lanes (robots apart inside any arena, failed).

    The state: (rob, lane, sums, failed, entered, fail_step, goal_step, counts, remaining, steps, trial).
    """
    rob = np.zeros((ROB_FIELDS, n, lanes), dtype=np.float32)
    for i in range(n):
        rob[F_X, i, :] = 0.3 * (i % 8 + 1)
        rob[F_Y, i, :] = 0.3 * (i // 8 + 1)
    return (rob, np.zeros((LANE_FIELDS, lanes), dtype=np.float32), np.zeros((n + 2, lanes)),
            np.ones((n, lanes), dtype=np.bool_), np.zeros((n, lanes), dtype=np.bool_),
            np.full((n, lanes), -1, dtype=np.int64), np.full((n, lanes), -1, dtype=np.int64), np.zeros(lanes),
            np.zeros(lanes), np.zeros(lanes, dtype=np.int64), np.full(lanes, -1, dtype=np.int64))


@njit(cache=True, error_model="numpy")
def run_block(trials: TrialInputs, b: int, blocks: int, world: WorldArrays, robot: RobotArrays, task: TaskRules,
              lanes: int, out: TrialOutputs) -> None:
    """Run block ``b``'s trials (b, b + blocks, ...) on ``lanes`` lanes to their ends; see the module doc.

    Once no trial waits and at most half the lanes run one, the running trials move to a block of
    half the width (not below ``MIN_LANES``): a trial's arithmetic does not depend on its lane.
    """
    n = world.robots
    shapes = lane_shapes(world, robot, task)
    rob, lane, sums, failed, entered, fail_step, goal_step, counts, remaining, steps, trial = new_block(n, lanes)
    k = b
    for w in range(lanes):
        trial[w] = next_trial(trials, k, blocks, w, world, robot, task, rob, lane, sums, failed, entered,
                              fail_step, goal_step, counts, remaining, out)
        k = trial[w] + blocks if trial[w] >= 0 else trials.params.shape[0]
    width = lanes
    while True:
        k = run_cycles(trials, k, blocks, world, robot, shapes, task, rob, lane, sums, failed, entered, fail_step,
                       goal_step, counts, remaining, steps, trial, out)
        if (trial >= 0).sum() == 0:
            return
        width = max(width // 2, MIN_LANES)
        old = (rob, lane, sums, failed, entered, fail_step, goal_step)
        old_counts, old_remaining, old_steps, old_trial = counts, remaining, steps, trial
        rob, lane, sums, failed, entered, fail_step, goal_step, counts, remaining, steps, trial = new_block(n, width)
        j = 0
        for w in range(old_trial.shape[0]):
            if old_trial[w] >= 0:
                rob[:, :, j], lane[:, j], sums[:, j] = old[0][:, :, w], old[1][:, w], old[2][:, w]
                failed[:, j], entered[:, j] = old[3][:, w], old[4][:, w]
                fail_step[:, j], goal_step[:, j] = old[5][:, w], old[6][:, w]
                counts[j], remaining[j] = old_counts[w], old_remaining[w]
                steps[j], trial[j] = old_steps[w], old_trial[w]
                j += 1


@njit(cache=True, error_model="numpy")
def run_cycles(trials: TrialInputs, k: int, blocks: int, world: WorldArrays, robot: RobotArrays, shapes: LaneShapes,
               task: TaskRules, rob: np.ndarray, lane: np.ndarray, sums: np.ndarray, failed: np.ndarray,
               entered: np.ndarray, fail_step: np.ndarray, goal_step: np.ndarray, counts: np.ndarray,
               remaining: np.ndarray, steps: np.ndarray, trial: np.ndarray, out: TrialOutputs) -> int:
    """Run a block's cycles until its trials are over or it should narrow (``run_block``); returns the next trial.

    A numba kernel: one cycle of every lane a loop pass, the scratch allocated once.
    """
    n, lanes = rob.shape[1], rob.shape[2]
    f32 = np.float32
    d2 = np.zeros((n, n, lanes), dtype=f32)
    dist = np.ones((2, n, n, lanes), dtype=f32)
    rank = np.zeros((n, lanes), dtype=f32)
    rel = np.zeros((2, lanes), dtype=f32)
    tmp = np.zeros((SCRATCH_FIELDS, lanes), dtype=f32)
    rays = np.zeros((5, shapes.ir_cos.shape[0], lanes), dtype=f32)
    res = np.zeros((3, lanes), dtype=f32)
    pushed = np.zeros((n, lanes), dtype=np.bool_)
    moved = np.zeros(lanes, dtype=np.bool_)
    spread, working, new = np.zeros(lanes, dtype=f32), np.zeros(lanes, dtype=f32), np.zeros(lanes)
    while True:
        active = 0
        for w in range(lanes):  # trials over (at their start too), scored and replaced
            t = trial[w]
            while t >= 0 and (counts[w] >= task.goal_count or steps[w] >= trials.max_steps[t]):
                score_lane(t, w, steps[w], rob, sums, failed, entered, fail_step, goal_step, task, world,
                           remaining[w], out)
                t = next_trial(trials, k, blocks, w, world, robot, task, rob, lane, sums, failed, entered,
                               fail_step, goal_step, counts, remaining, out)
                k = t + blocks if t >= 0 else trials.params.shape[0]
                steps[w] = 0
            trial[w] = t
            active += 1 if t >= 0 else 0
        if active == 0 or (k >= trials.params.shape[0] and lanes > MIN_LANES and 2 * active <= lanes):
            return k
        for w in range(lanes):
            t = trial[w]
            if t >= 0:
                sums[n + 1, w] += draw_failures(trials.seeds[t], steps[w], task.period_steps, trials.theta[t],
                                                task.failure_cap, failed[:, w], fail_step[:, w])
        spread_and_distances(rob, failed, d2, dist, spread, working)
        for w in range(lanes):
            sums[n, w] += spread[w]
        rob[F_BX] = rob[F_X]
        rob[F_BY] = rob[F_Y]
        lane_commands(rob, lane, failed, d2, dist, shapes, tmp, rays, res, rank, rel)
        lane_drive(rob, failed, shapes, pushed, moved)
        steps += 1
        lane_end_cycle(rob, failed, entered, goal_step, steps, world.goal_area, sums, new)
        counts += new
