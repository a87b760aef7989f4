"""The batch engine: K independent flocking trials of one world simulated at once (numba, parallel).

Each trial runs the same sensor, LD-law, kinematics and task functions that the ROS nodes call.
Trials are independent units of parallel work, so a finished trial stops costing compute
(dynamic scheduling hands the freed thread the next waiting trial), and every random draw comes
from a counter-based generator keyed by the trial's seed: a result depends only on (world,
robot model, parameters, theta, seed, timeout, controller, noise), never on batch size, batch
composition or thread count.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numba
import numpy as np
from numba import njit, prange

from ld_flocking.law import CONTROLLER_BOIDS, CONTROLLERS, FRONT_SECTOR, ld_step, odometry_delta
from ld_flocking.params import PARAM_BOUNDS, LDParams
from swarm_sim.geometry import START_CLEARANCE, build_proximity_grid, sample_start_poses, segments_to_boxes
from swarm_sim.kinematics import drive_step
from swarm_sim.sensors import cast_ir, goal_vector, pairwise_d2, sense_neighbours
from swarm_sim.world import RobotModel, World, load_robot, load_world

from .task import TaskConfig, draw_failures, in_area, mean_success_path, mean_working_distance, trial_cost

SENSOR_RANGE = PARAM_BOUNDS["M"][1]  # m: the emulated range/bearing sensor's physical reach
MAX_TIMEOUT = 36000.0  # s

# Columns of the per-trial result row.
R_T, R_D, R_I, R_C, R_COMPLETED, R_FAILURES, R_STEPS = range(7)


class SpecError(ValueError):
    """A trial specification is out of range."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial to simulate. theta: failure probability per robot per failure period, in [0, 1]."""

    params: LDParams = field(default_factory=LDParams)
    theta: float = 0.0
    seed: int = 0
    timeout: float = 600.0  # s of simulated time
    record: bool = False  # keep the full trajectory
    controller: str = "ld"  # "ld", "centring" or "boids"
    range_noise: float = 0.0  # m, standard deviation
    bearing_noise: float = 0.0  # rad, standard deviation

    def __post_init__(self) -> None:
        if not isinstance(self.params, LDParams):
            raise SpecError(f"params must be LDParams, got {type(self.params).__name__}")
        for name, low, high in (("theta", 0.0, 1.0), ("timeout", 1e-3, MAX_TIMEOUT),
                                ("range_noise", 0.0, 10.0), ("bearing_noise", 0.0, math.pi)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not low <= value <= high:
                raise SpecError(f"{name} must be a finite number in [{low}, {high}], got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or not 0 <= int(self.seed) < 2**63:
            raise SpecError(f"seed must be an integer in [0, 2**63), got {self.seed!r}")
        if self.controller not in CONTROLLERS:
            raise SpecError(f"unknown controller '{self.controller}' (known: {', '.join(CONTROLLERS)})")


@dataclass(frozen=True)
class Trajectory:
    """Recorded trial: poses[s, i] = (x, y, heading) in the world frame (m, rad) at time[s] (s)."""

    time: np.ndarray
    poses: np.ndarray
    failed_at: np.ndarray  # (n,) s, NaN for robots that never failed
    entered_at: np.ndarray  # (n,) s, NaN for robots that never entered B


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial: T (s), D (m), I (m), C (cost), completed, failures, robot outcomes."""

    T: float
    D: float
    I: float
    C: float
    completed: bool
    failures: int
    failed_at: np.ndarray
    entered_at: np.ndarray
    path_length: np.ndarray
    trajectory: Trajectory | None = None


@njit(cache=True, error_model="numpy")
def simulate_trial(params: np.ndarray, theta: float, seed: int, max_steps: int, controller: int,
                   range_noise: float, bearing_noise: float, n: int,
                   side: float, start_area: np.ndarray, goal_area: np.ndarray, goal_x: float, goal_y: float,
                   cylinders: np.ndarray, boxes: np.ndarray, ir_grid: np.ndarray, contact_grid: np.ndarray,
                   robot: np.ndarray, ir_cos: np.ndarray,
                   ir_sin: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray, dt: float, period_steps: int, failure_cap: int,
                   goal_count: int, weights: np.ndarray, record: bool, trajectory: np.ndarray,
                   result: np.ndarray, fail_step: np.ndarray, goal_step: np.ndarray, path: np.ndarray) -> None:
    """Run one trial to its end; writes the result row, per-robot step indices and path lengths."""
    radius, wheel_base, max_wheel, ir_min, ir_max, ir_trigger, avoid_speed = (
        robot[0], robot[1], robot[2], robot[3], robot[4], robot[5], robot[6])
    hold_spin = robot[7] != 0.0
    px = np.empty(n)
    py = np.empty(n)
    heading = np.empty(n)
    ok = sample_start_poses(seed, start_area, n, radius, START_CLEARANCE, px, py, heading)
    if not ok:
        result[:] = np.nan
        return
    prev_x = px.copy()
    prev_y = py.copy()
    prev_h = heading.copy()
    com_x = np.zeros(n)
    com_y = np.zeros(n)
    has_prev = np.zeros(n, dtype=np.bool_)
    spin = np.zeros(n)
    failed = np.zeros(n, dtype=np.bool_)
    movable = np.ones(n, dtype=np.bool_)
    entered = np.zeros(n, dtype=np.bool_)
    cos_h = np.empty(n)
    sin_h = np.empty(n)
    left = np.zeros(n)
    right = np.zeros(n)
    d2 = np.empty((n, n))
    noisy = range_noise > 0.0 or bearing_noise > 0.0
    limit = n if (noisy or controller == CONTROLLER_BOIDS) else int(params[1])
    sense_range = SENSOR_RANGE if noisy else params[3]
    order = np.zeros(max(n, 1), dtype=np.int64)
    ranges = np.zeros(max(n, 1))
    bear_x = np.zeros(max(n, 1))
    bear_y = np.zeros(max(n, 1))
    head_x = np.zeros(max(n, 1))
    head_y = np.zeros(max(n, 1))
    ir = np.empty(ir_cos.shape[0])
    fail_step[:] = -1
    goal_step[:] = -1
    path[:] = 0.0
    failures = 0
    n_entered = 0
    spread_sum = 0.0
    step = 0
    for i in range(n):
        if in_area(px[i], py[i], goal_area):
            entered[i] = True
            goal_step[i] = 0
            n_entered += 1
    while step < max_steps and n_entered < goal_count:
        if record:
            for i in range(n):
                trajectory[step, i, 0] = px[i]
                trajectory[step, i, 1] = py[i]
                trajectory[step, i, 2] = heading[i]
        if step > 0 and step % period_steps == 0 and theta > 0.0:
            new = draw_failures(seed, step // period_steps, theta, failed, failure_cap)
            if new > 0:
                failures += new
                for i in range(n):
                    if failed[i] and fail_step[i] < 0:
                        fail_step[i] = step
                        movable[i] = False
        for i in range(n):
            cos_h[i] = math.cos(heading[i])
            sin_h[i] = math.sin(heading[i])
        pairwise_d2(px, py, d2)
        spread_sum += mean_working_distance(d2, failed)
        for i in range(n):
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
            dh, ex, ey = odometry_delta(prev_x[i], prev_y[i], prev_h[i], px[i], py[i], heading[i])
            l, r, cx, cy, spin[i] = ld_step(params, count, ranges, bear_x, bear_y, head_x, head_y, gx, gy,
                                            has_prev[i], com_x[i], com_y[i], dh, ex, ey, ir, ir_left, ir_front,
                                            ir_trigger, avoid_speed, max_wheel, controller, spin[i], hold_spin)
            left[i] = l
            right[i] = r
            com_x[i] = cx
            com_y[i] = cy
            has_prev[i] = True
            prev_x[i] = px[i]
            prev_y[i] = py[i]
            prev_h[i] = heading[i]
        drive_step(px, py, heading, left, right, movable, wheel_base, radius, side, cylinders, boxes, contact_grid, dt)
        step += 1
        for i in range(n):
            if movable[i]:
                path[i] += math.sqrt((px[i] - prev_x[i]) ** 2 + (py[i] - prev_y[i]) ** 2)
            if not entered[i] and in_area(px[i], py[i], goal_area):
                entered[i] = True
                goal_step[i] = step
                n_entered += 1
    if record:
        for i in range(n):
            trajectory[step, i, 0] = px[i]
            trajectory[step, i, 1] = py[i]
            trajectory[step, i, 2] = heading[i]
    t = step * dt
    d = mean_success_path(path, entered)
    spread = spread_sum / step if step > 0 else 0.0
    result[0] = t
    result[1] = d
    result[2] = spread
    result[3] = trial_cost(t, d, spread, weights)
    result[4] = 1.0 if n_entered >= goal_count else 0.0
    result[5] = failures
    result[6] = step


@njit(parallel=True, cache=True, error_model="numpy")
def _run_batch(params: np.ndarray, theta: np.ndarray, seeds: np.ndarray, max_steps: np.ndarray,
               controller: np.ndarray, noise: np.ndarray, record_slot: np.ndarray, trajectories: np.ndarray,
               n: int, side: float, start_area: np.ndarray, goal_area: np.ndarray, goal_x: float, goal_y: float,
               cylinders: np.ndarray, boxes: np.ndarray, ir_grid: np.ndarray, contact_grid: np.ndarray,
                   robot: np.ndarray, ir_cos: np.ndarray,
               ir_sin: np.ndarray, ir_left: np.ndarray, ir_front: np.ndarray, dt: float, period_steps: int, failure_cap: int,
               goal_count: int, weights: np.ndarray, results: np.ndarray, fail_step: np.ndarray,
               goal_step: np.ndarray, path: np.ndarray) -> None:
    for k in prange(params.shape[0]):
        slot = record_slot[k]
        record = slot >= 0
        trajectory = trajectories[max(slot, 0)]
        simulate_trial(params[k], theta[k], seeds[k], max_steps[k], controller[k], noise[k, 0], noise[k, 1], n,
                       side, start_area, goal_area, goal_x, goal_y, cylinders, boxes, ir_grid, contact_grid,
                       robot, ir_cos, ir_sin,
                       ir_left, ir_front, dt, period_steps, failure_cap, goal_count, weights, record, trajectory,
                       results[k], fail_step[k], goal_step[k], path[k])


def robot_vector(robot: RobotModel) -> np.ndarray:
    """Robot constants in the layout the kernels read."""
    return np.array([robot.radius, robot.wheel_base, robot.max_wheel_speed, robot.ir_min_range,
                     robot.ir_max_range, robot.ir_trigger, robot.avoid_speed, float(robot.avoid_hold_spin)],
                    dtype=np.float64)


class BatchEngine:
    """Simulates many independent trials of one world; see the module docstring."""

    def __init__(self, world: World | str, robot: RobotModel | str = "moorebot", dt: float = 0.1,
                 task: TaskConfig | None = None, threads: int | None = None, chunk_size: int = 2) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 1e-3 <= dt <= 1.0):
            raise SpecError(f"dt must be in [0.001, 1] s, got {dt!r}")
        self.world = load_world(world)
        self.robot = load_robot(robot)
        self.dt = float(dt)
        self.task = task or TaskConfig()
        self.threads = threads
        self.chunk_size = chunk_size
        period_steps = self.task.failure_period / self.dt
        if abs(period_steps - round(period_steps)) > 1e-9 or round(period_steps) < 1:
            raise SpecError(f"the failure period ({self.task.failure_period} s) must be a whole number of cycles of {self.dt} s")
        self._period_steps = int(round(period_steps))
        self._boxes = segments_to_boxes(self.world.segments)
        self._robot = robot_vector(self.robot)
        side = self.world.arena_side
        self._ir_grid = build_proximity_grid(side, self.world.cylinders, self._boxes, self.robot.radius + self.robot.ir_trigger)
        self._contact_grid = build_proximity_grid(side, self.world.cylinders, self._boxes, self.robot.radius)
        angles = self.robot.ir_angle_array()
        self._ir_cos = np.cos(angles)
        self._ir_sin = np.sin(angles)
        self._ir_left = angles > 0.0
        self._ir_front = np.abs(angles) < FRONT_SECTOR

    def steps_for(self, timeout: float) -> int:
        """Number of sensory cycles in a timeout of ``timeout`` s."""
        return int(math.ceil(timeout / self.dt - 1e-9))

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
        params = np.stack([spec.params.as_array() for spec in specs])
        theta = np.array([spec.theta for spec in specs], dtype=np.float64)
        seeds = np.array([int(spec.seed) for spec in specs], dtype=np.int64)
        max_steps = np.array([self.steps_for(spec.timeout) for spec in specs], dtype=np.int64)
        controller = np.array([CONTROLLERS[spec.controller] for spec in specs], dtype=np.int64)
        noise = np.array([[spec.range_noise, spec.bearing_noise] for spec in specs], dtype=np.float64)
        recorded = [index for index, spec in enumerate(specs) if spec.record]
        record_slot = np.full(k, -1, dtype=np.int64)
        record_slot[recorded] = np.arange(len(recorded))
        longest = int(max_steps[recorded].max()) + 1 if recorded else 1
        trajectories = np.zeros((max(len(recorded), 1), longest, n, 3))
        results = np.zeros((k, 7))
        fail_step = np.zeros((k, n), dtype=np.int64)
        goal_step = np.zeros((k, n), dtype=np.int64)
        path = np.zeros((k, n))
        area_a = self.world.area_array("start")
        area_b = self.world.area_array("goal")
        goal_x, goal_y = self.world.goal_centre
        previous_threads = numba.get_num_threads()
        if self.threads:
            numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        try:
            with numba.parallel_chunksize(self.chunk_size):
                _run_batch(params, theta, seeds, max_steps, controller, noise, record_slot, trajectories, n,
                           self.world.arena_side, area_a, area_b, goal_x, goal_y, self.world.cylinders,
                           self._boxes, self._ir_grid, self._contact_grid, self._robot, self._ir_cos, self._ir_sin, self._ir_left, self._ir_front, self.dt,
                           self._period_steps, self.task.failure_cap(n), self.task.goal_count(n),
                           self.task.weights.as_array(), results, fail_step, goal_step, path)
        finally:
            numba.set_num_threads(previous_threads)
        if np.isnan(results[:, R_T]).any():
            raise SpecError(f"the {n} robots of world '{self.world.name}' do not fit in its start area")
        out = []
        for index in range(k):
            failed_at = np.where(fail_step[index] >= 0, fail_step[index] * self.dt, np.nan)
            entered_at = np.where(goal_step[index] >= 0, goal_step[index] * self.dt, np.nan)
            trajectory = None
            if record_slot[index] >= 0:
                steps = int(results[index, R_STEPS])
                trajectory = Trajectory(time=np.arange(steps + 1) * self.dt,
                                        poses=trajectories[record_slot[index], : steps + 1].copy(),
                                        failed_at=failed_at, entered_at=entered_at)
            row = results[index]
            out.append(TrialResult(T=float(row[R_T]), D=float(row[R_D]), I=float(row[R_I]), C=float(row[R_C]),
                                   completed=bool(row[R_COMPLETED]), failures=int(row[R_FAILURES]),
                                   failed_at=failed_at, entered_at=entered_at, path_length=path[index].copy(),
                                   trajectory=trajectory))
        return out
