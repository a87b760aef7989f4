"""One trial stepped cycle by cycle over any physics backend, without ROS.

This is the reference for the ROS graph, split the same way: ``TrialBook`` is the trial manager's
part (failures, spread, paths, entry into B, scoring), ``RobotController`` is one LD node's part,
and the backend plus ``emulate_range_bearing`` is the simulator's. With the ``batch`` backend a
stepped trial reproduces the batch engine's result for the same spec.
"""
from __future__ import annotations

import numpy as np

from flocking_core.ld.controller import RobotController
from flocking_core.ld.law import RANGE_BEARING_CONTROLLERS
from flocking_core.physics import make_backend
from flocking_core.trial.book import TrialBook
from flocking_core.trial.spec import TrialResult, TrialSpec
from flocking_core.trial.task import TaskConfig
from flocking_core.world.geometry import start_poses
from flocking_core.world.layout import RobotModel, World, load_robot, load_world
from flocking_core.world.sensing import SENSOR_RANGE, emulate_range_bearing


def run_stepped_trial(spec: TrialSpec, world: World | str, backend: str = "batch",
                      robot: RobotModel | str = "moorebot", dt: float = 0.1, task: TaskConfig | None = None,
                      backend_options: dict | None = None) -> TrialResult:
    """Run one trial cycle by cycle on a physics backend (``batch`` or ``pybullet``, with its options)."""
    if spec.controller not in RANGE_BEARING_CONTROLLERS:
        raise ValueError(f"the stepped (ROS-shaped) trial runs the {' and '.join(RANGE_BEARING_CONTROLLERS)} "
                         f"controllers; {spec.controller} needs neighbour headings")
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
