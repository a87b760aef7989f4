"""The batch engine: K independent flocking trials of one world simulated at once (numba, parallel).

Each trial runs the same sensor, LD-law, kinematics and task functions that the ROS nodes call:
the task rules of ``flocking_core.trial.loop`` (also run by the stepped ``TrialBook``) and the
robot side's ``flocking_core.ld.controller.controller_update`` (also run by every LD node).
Trials are independent units of parallel work, so a finished trial stops costing compute
(dynamic scheduling hands the freed thread the next waiting trial), and every random draw comes
from a counter-based generator keyed by the trial's seed: a result depends only on (world,
robot model, parameters, theta, seed, timeout, controller, noise), never on batch size, batch
composition or thread count.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numba
import numpy as np
from numba import njit, prange

from flocking_core.ld.law import CONTROLLERS, FRONT_SECTOR
from flocking_core.trial.kernel import ROBOT_BLOCK_ROBOTS, simulate_trial
from flocking_core.trial.lanes import MIN_LANES, run_lanes
from flocking_core.trial.loop import (
    R_STEPS,
    R_T,
    RESULT_SIZE,
    trial_result,
)
from flocking_core.trial.records import RobotArrays, TaskRules, TrialInputs, TrialOutputs, WorldArrays
from flocking_core.trial.spec import SpecError, TrialResult, TrialSpec
from flocking_core.trial.task import TaskConfig, timeout_steps
from flocking_core.world.geometry import build_proximity_grid, segments_to_boxes
from flocking_core.world.layout import RobotModel, World, load_robot, load_world
from flocking_core.world.start import START_CLEARANCE, check_fit

LANES = 64  # trials side by side in a block of the lane engine (exact=False): four float32 AVX-512 registers
CELL_ROBOTS = 80  # robots from which BatchEngine uses cell lists by default (measured crossover: docs/SCALE.md)


@njit(parallel=True, cache=True, error_model="numpy")
def _run_batch(trials: TrialInputs, world: WorldArrays, robot: RobotArrays, task: TaskRules, cells: bool,
               spread_pairs: int, out: TrialOutputs) -> None:
    """Every trial of a batch (row k of the per-trial arrays), in parallel; see ``simulate_trial``."""
    for k in prange(trials.params.shape[0]):
        simulate_trial(trials, k, world, robot, task, cells, spread_pairs, 0, out)


@njit(cache=True, error_model="numpy")
def _run_blocked(trials: TrialInputs, world: WorldArrays, robot: RobotArrays, task: TaskRules, spread_pairs: int,
                 blocks: int, out: TrialOutputs) -> None:
    """Every trial of a batch in turn on the cell path, each cycle's commands in ``blocks`` parallel blocks."""
    for k in range(trials.params.shape[0]):
        simulate_trial(trials, k, world, robot, task, True, spread_pairs, blocks, out)


def robot_arrays(robot: RobotModel) -> RobotArrays:
    """Return the robot model's constants and IR sensors as the kernels read them."""
    angles = robot.ir_angle_array()
    return RobotArrays(radius=float(robot.radius), wheel_base=float(robot.wheel_base),
                       max_wheel_speed=float(robot.max_wheel_speed), ir_min_range=float(robot.ir_min_range),
                       ir_max_range=float(robot.ir_max_range), ir_trigger=float(robot.ir_trigger),
                       avoid_speed=float(robot.avoid_speed), hold_spin=bool(robot.avoid_hold_spin),
                       ir_cos=np.cos(angles), ir_sin=np.sin(angles), ir_left=angles > 0.0,
                       ir_front=np.abs(angles) < FRONT_SECTOR)


def world_arrays(world: World, robot: RobotModel) -> WorldArrays:
    """Return the world as the kernels read it, with the proximity grids of ``robot``'s IR casts and contacts."""
    side = float(world.arena_side)
    boxes = segments_to_boxes(world.segments)
    goal_x, goal_y = world.goal_centre
    return WorldArrays(robots=int(world.robots), side=side, start_area=world.area_array("start"),
                       goal_area=world.area_array("goal"), goal_x=float(goal_x), goal_y=float(goal_y),
                       cylinders=world.cylinders, boxes=boxes,
                       ir_grid=build_proximity_grid(side, world.cylinders, boxes, robot.radius + robot.ir_trigger),
                       contact_grid=build_proximity_grid(side, world.cylinders, boxes, robot.radius))


class BatchEngine:
    """Simulates many independent trials of one world; see the module docstring."""

    def __init__(self, world: World | str, robot: RobotModel | str = "moorebot", dt: float = 0.1,
                 task: TaskConfig | None = None, threads: int | None = None, chunk_size: int = 2,
                 cells: bool | None = None, spread_pairs: int = 0, exact: bool = True, lanes: int = LANES) -> None:
        """Set up one world; ``cells`` (None: from CELL_ROBOTS on) and ``spread_pairs`` as in ``simulate_trial``.

        ``exact=False`` runs the trials it can on the lane engine (``trial.lanes``, ``lanes`` trials side
        by side): the direct path's trials without sensing noise or recorded poses. Their results agree
        with the exact engine's in distribution, not bit for bit (tests/test_lane_engine.py); every other
        trial, and every trial of a cell-list or sampled-spread engine, runs on the exact kernel.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 1e-3 <= dt <= 1.0):
            raise SpecError(f"dt must be in [0.001, 1] s, got {dt!r}")
        self.world = load_world(world)
        self.robot = load_robot(robot)
        if isinstance(spread_pairs, bool) or not isinstance(spread_pairs, int) or not 0 <= spread_pairs <= 1 << 20:
            raise SpecError(f"spread_pairs must be an integer in [0, 2^20], got {spread_pairs!r}")
        self.cells = bool(self.world.robots >= CELL_ROBOTS if cells is None else cells)
        self.spread_pairs = spread_pairs
        if isinstance(lanes, bool) or not isinstance(lanes, int) or not 1 <= lanes <= 256:
            raise SpecError(f"lanes must be an integer in [1, 256], got {lanes!r}")
        self.exact = bool(exact)
        self.lanes = lanes
        check_fit(self.world.robots, self.world.area_array("start"), self.robot.radius, START_CLEARANCE,
                  f"world '{self.world.name}'", error=SpecError)
        self.dt = float(dt)
        self.task = task or TaskConfig()
        self.threads = threads
        self.chunk_size = chunk_size
        self._period_steps = self.task.period_steps(self.dt)
        self._world = world_arrays(self.world, self.robot)
        self._robot = robot_arrays(self.robot)

    def run(self, specs: Sequence[TrialSpec]) -> list[TrialResult]:
        """Simulate every spec and return one result per spec, in order."""
        specs = list(specs)
        if not specs:
            return []
        for index, spec in enumerate(specs):
            if not isinstance(spec, TrialSpec):
                raise SpecError(f"specs[{index}] is a {type(spec).__name__}, not a TrialSpec")
        k = len(specs)
        n = self.world.robots
        max_steps = np.array([timeout_steps(spec.timeout, self.dt) for spec in specs], dtype=np.int64)
        recorded = [index for index, spec in enumerate(specs) if spec.record]
        record_slot = np.full(k, -1, dtype=np.int64)
        record_slot[recorded] = np.arange(len(recorded))
        longest = int(max_steps[recorded].max()) + 1 if recorded else 1
        trajectories = np.zeros((max(len(recorded), 1), longest, n, 3))
        results = np.zeros((k, RESULT_SIZE))
        fail_step = np.zeros((k, n), dtype=np.int64)
        goal_step = np.zeros((k, n), dtype=np.int64)
        path = np.zeros((k, n))
        self._run_kernel(specs, max_steps, record_slot, TrialOutputs(results, fail_step, goal_step, path, trajectories))
        if np.isnan(results[:, R_T]).any():
            raise SpecError(f"the {n} robots of world '{self.world.name}' do not fit in its start area")
        out = []
        for index in range(k):
            slot = record_slot[index]
            poses = trajectories[slot, : int(results[index, R_STEPS]) + 1].copy() if slot >= 0 else None
            out.append(trial_result(results[index], fail_step[index], goal_step[index], path[index], self.dt, poses))
        return out

    def _run_kernel(self, specs: list[TrialSpec], max_steps: np.ndarray, record_slot: np.ndarray,
                    out: TrialOutputs) -> None:
        """Run the parallel kernel over every spec (on ``threads`` threads if given) into the output arrays."""
        trials = TrialInputs(
            params=np.stack([spec.params.as_array() for spec in specs]),
            theta=np.array([spec.theta for spec in specs], dtype=np.float64),
            seeds=np.array([int(spec.seed) for spec in specs], dtype=np.int64), max_steps=max_steps,
            controller=np.array([CONTROLLERS[spec.controller] for spec in specs], dtype=np.int64),
            range_noise=np.array([spec.range_noise for spec in specs], dtype=np.float64),
            bearing_noise=np.array([spec.bearing_noise for spec in specs], dtype=np.float64), record_slot=record_slot)
        n = self.world.robots
        task = TaskRules(dt=self.dt, period_steps=int(self._period_steps), failure_cap=int(self.task.failure_cap(n)),
                         goal_count=int(self.task.goal_count(n)), weights=self.task.weights.as_array())
        previous_threads = numba.get_num_threads()
        if self.threads:
            numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
        try:
            laned = self._laned(specs)
            if laned.any():
                split_run(trials, out, laned, lambda sub_in, sub_out: self._run_lanes(sub_in, task, sub_out))
            if not laned.all():
                split_run(trials, out, ~laned, lambda sub_in, sub_out: self._run_exact(sub_in, task, sub_out))
        finally:
            numba.set_num_threads(previous_threads)

    def _laned(self, specs: list[TrialSpec]) -> np.ndarray:
        """Tell, per spec, whether it runs on the lane engine (``exact=False``; see ``__init__``)."""
        if self.exact or self.cells or self.spread_pairs:
            return np.zeros(len(specs), dtype=bool)
        return np.array([not spec.record and spec.range_noise == 0.0 and spec.bearing_noise == 0.0
                         for spec in specs], dtype=bool)

    def _run_exact(self, trials: TrialInputs, task: TaskRules, out: TrialOutputs) -> None:
        """Run the exact kernel (``kernel.simulate_trial``) over every trial.

        Fewer cell-path trials than threads, of ROBOT_BLOCK_ROBOTS robots or more: one trial at a time,
        its robots' commands in blocks on every thread (4 a thread, taken dynamically); else a trial a thread.
        """
        threads = numba.get_num_threads()
        if self.cells and threads > 1 and self.world.robots >= ROBOT_BLOCK_ROBOTS and trials.params.shape[0] < threads:
            with numba.parallel_chunksize(1):
                _run_blocked(trials, self._world, self._robot, task, self.spread_pairs, 4 * threads, out)
            return
        with numba.parallel_chunksize(self.chunk_size):
            _run_batch(trials, self._world, self._robot, task, self.cells, self.spread_pairs, out)

    def _run_lanes(self, trials: TrialInputs, task: TaskRules, out: TrialOutputs) -> None:
        """Run the lane engine over every trial: one block a thread (fewer for a batch under MIN_LANES a thread).

        A block's last trials run with its other lanes idle, so more blocks cost more: 1,000 paper-bench
        trials on 2 threads gave 6.7-7.4 M robot-steps per CPU second with one block a thread, 6.0 with
        two, 5.3-5.4 with four (docs/SCALE.md, 32 float64 lanes). A small batch's blocks are narrower
        (``lanes.block_width``), so that 40 trials run on two threads of 32 lanes, not one of 64.
        """
        k = trials.params.shape[0]
        blocks = max(1, min(numba.get_num_threads(), -(-k // min(self.lanes, MIN_LANES))))
        with numba.parallel_chunksize(1):
            run_lanes(trials, self._world, self._robot, task, blocks, self.lanes, out)


def split_run(trials: TrialInputs, out: TrialOutputs, rows: np.ndarray,
              run: Callable[[TrialInputs, TrialOutputs], None]) -> None:
    """Run ``run`` on the trials of ``rows`` (bool, per trial) alone and write their outputs back in place."""
    if rows.all():
        run(trials, out)
        return
    sub_in = TrialInputs(*(field[rows] for field in trials))
    sub_out = TrialOutputs(out.results[rows], out.fail_step[rows], out.goal_step[rows], out.path[rows],
                           out.trajectories)
    run(sub_in, sub_out)
    out.results[rows], out.fail_step[rows], out.goal_step[rows], out.path[rows] = sub_out[:4]
