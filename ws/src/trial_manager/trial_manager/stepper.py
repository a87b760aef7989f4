"""One trial stepped cycle by cycle over any physics backend, without ROS.

This is the reference for the ROS graph, split the same way: ``TrialBook`` is the trial manager's
part (failures, spread, paths, entry into B, scoring), ``robot_command`` is one LD node's part, and
the backend plus ``emulate_range_bearing`` is the simulator's. With the ``batch`` backend a stepped
trial reproduces the batch engine's result for the same spec.
"""
from __future__ import annotations

import math

import numpy as np

from ld_flocking.controller import RobotController
from swarm_sim.backends import make_backend
from swarm_sim.geometry import start_poses
from swarm_sim.sensors import emulate_range_bearing, pairwise_d2
from swarm_sim.world import RobotModel, World, load_robot, load_world

from .engine import SENSOR_RANGE, TrialResult, TrialSpec
from .task import TaskConfig, draw_failures, in_area, mean_success_path, mean_working_distance, trial_cost


class TrialBook:
    """The task rules of one trial applied cycle by cycle (what the trial manager node keeps).

    Call ``begin_cycle`` with the poses at the start of cycle ``step`` (before sensing) and
    ``end_cycle`` with the poses after the cycle's motion.
    """

    def __init__(self, world: World, spec: TrialSpec, dt: float, task: TaskConfig | None = None) -> None:
        self.world = world
        self.spec = spec
        self.dt = dt
        self.task = task or TaskConfig()
        self.n = world.robots
        self.period_steps = int(round(self.task.failure_period / dt))
        self.max_steps = int(math.ceil(spec.timeout / dt - 1e-9))
        self.cap = self.task.failure_cap(self.n)
        self.goal_count = self.task.goal_count(self.n)
        self.failed = np.zeros(self.n, dtype=np.bool_)
        self.entered = np.zeros(self.n, dtype=np.bool_)
        self.fail_step = np.full(self.n, -1, dtype=np.int64)
        self.goal_step = np.full(self.n, -1, dtype=np.int64)
        self.path = np.zeros(self.n)
        self.spread_sum = 0.0
        self.step = 0
        self._goal_area = world.area_array("goal")
        self._d2 = np.empty((self.n, self.n))

    def mark_start(self, poses: np.ndarray) -> None:
        """Robots that start inside B count as entered at step 0."""
        for i in range(self.n):
            if in_area(poses[i, 0], poses[i, 1], self._goal_area) and not self.entered[i]:
                self.entered[i] = True
                self.goal_step[i] = 0

    def fail(self, robot: int) -> bool:
        """Fail one robot now (on request); False if it had already failed."""
        if not 0 <= robot < self.n:
            raise IndexError(f"robot {robot} does not exist (robots 0..{self.n - 1})")
        if self.failed[robot]:
            return False
        self.failed[robot] = True
        self.fail_step[robot] = self.step
        return True

    def begin_cycle(self, poses: np.ndarray) -> list[int]:
        """Random failures due at this cycle (returned), then the spread of the working robots."""
        newly: list[int] = []
        if self.step > 0 and self.step % self.period_steps == 0 and self.spec.theta > 0.0:
            before = self.failed.copy()
            draw_failures(int(self.spec.seed), self.step // self.period_steps, self.spec.theta, self.failed, self.cap)
            newly = [int(i) for i in np.flatnonzero(self.failed & ~before)]
            self.fail_step[newly] = self.step
        pairwise_d2(np.ascontiguousarray(poses[:, 0]), np.ascontiguousarray(poses[:, 1]), self._d2)
        self.spread_sum += mean_working_distance(self._d2, self.failed)
        return newly

    def end_cycle(self, before: np.ndarray, after: np.ndarray) -> bool:
        """Path lengths and entries into B after the cycle's motion; True when the trial is over."""
        self.step += 1
        moved = ~self.failed
        self.path[moved] += np.sqrt((after[moved, 0] - before[moved, 0]) ** 2 + (after[moved, 1] - before[moved, 1]) ** 2)
        for i in range(self.n):
            if not self.entered[i] and in_area(after[i, 0], after[i, 1], self._goal_area):
                self.entered[i] = True
                self.goal_step[i] = self.step
        return self.done

    @property
    def done(self) -> bool:
        return bool(self.entered.sum() >= self.goal_count or self.step >= self.max_steps)

    def result(self) -> TrialResult:
        t = self.step * self.dt
        d = mean_success_path(self.path, self.entered)
        spread = self.spread_sum / self.step if self.step > 0 else 0.0
        cost = trial_cost(t, d, spread, self.task.weights.as_array())
        return TrialResult(T=t, D=float(d), I=float(spread), C=float(cost),
                           completed=bool(self.entered.sum() >= self.goal_count), failures=int(self.failed.sum()),
                           failed_at=np.where(self.fail_step >= 0, self.fail_step * self.dt, np.nan),
                           entered_at=np.where(self.goal_step >= 0, self.goal_step * self.dt, np.nan),
                           path_length=self.path.copy())


def run_stepped_trial(spec: TrialSpec, world: World | str, backend: str = "batch", robot: RobotModel | str = "moorebot",
                      dt: float = 0.1, task: TaskConfig | None = None, backend_options: dict | None = None) -> TrialResult:
    """Run one trial cycle by cycle on a physics backend (``batch`` or ``pybullet``, with its options)."""
    if spec.controller == "boids":
        raise ValueError("the stepped (ROS-shaped) trial runs the ld and centring controllers; boids needs neighbour headings")
    world = load_world(world)
    robot = load_robot(robot)
    physics = make_backend(backend, world, robot, dt, **(backend_options or {}))
    poses = start_poses(world, robot, spec.seed)
    physics.reset(poses)
    book = TrialBook(world, spec, dt, task)
    book.mark_start(poses)
    controllers = [RobotController(robot, spec.controller) for _ in range(world.robots)]
    params = spec.params.as_array()
    wheels = np.zeros((world.robots, 2))
    while not book.done:
        poses = physics.poses()
        for robot_index in book.begin_cycle(poses):
            physics.set_failed(robot_index)
        readings = emulate_range_bearing(poses, SENSOR_RANGE, world.goal_centre, spec.range_noise,
                                         spec.bearing_noise, int(spec.seed), book.step)
        ir = physics.ir_readings()
        for i, (_, ranges, bear_x, bear_y, gx, gy) in enumerate(readings):
            if book.failed[i]:
                wheels[i] = 0.0
                continue
            wheels[i] = controllers[i].command(params, ranges, bear_x, bear_y, gx, gy, ir[i], tuple(poses[i]))
        physics.step(wheels)
        book.end_cycle(poses, physics.poses())
    return book.result()
