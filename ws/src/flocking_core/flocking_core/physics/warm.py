"""Run every numba kernel a simulator node calls once, before the node reports ready (see ``world.warm``)."""
from __future__ import annotations

import numpy as np

from flocking_core.physics import make_backend
from flocking_core.world.layout import RobotModel, World
from flocking_core.world.warm import warm_sensing


def warm_backend(name: str, world: World, robot: RobotModel, dt: float) -> None:
    """Sense, reset, step and read a scratch backend ``name`` of ``world`` once (the node's own is untouched).

    IR is read twice: with the robots packed in A, and with one of them alone in B (a backend may take a
    different path, and kernel, for a robot without a neighbour in reach).
    """
    poses = warm_sensing(world, robot)
    alone = poses.copy()
    alone[0, :2] = world.goal_centre
    backend = make_backend(name, world, robot, dt)
    try:
        backend.reset(poses)
        backend.set_failed(0)
        backend.step(np.zeros((world.robots, 2)))
        backend.poses()
        backend.ir_readings()
        backend.reset(alone)
        backend.ir_readings()
    finally:
        close = getattr(backend, "close", None)
        if close is not None:
            close()
