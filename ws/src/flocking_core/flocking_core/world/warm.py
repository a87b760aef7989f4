"""Run the world's numba kernels once, so that a node compiles (or loads) them before it reports ready.

numba compiles a kernel on its first call, or loads it from the on-disk cache (``jit_cache``); either costs
from a tenth of a second (a load, and numba's own start-up on the first one) to many seconds (a compile on a
cold cache), and inside a ROS callback that time blocks the node's executor. A node therefore calls the
kernels it will use here, with the argument types of the real calls, before it creates its endpoints; a
warm cache makes that a load (``scripts/warm.sh`` fills it at setup).
"""
from __future__ import annotations

import numpy as np

from flocking_core.world.layout import RobotModel, World
from flocking_core.world.sensing import SENSOR_RANGE, IrCaster, emulate_range_bearing
from flocking_core.world.start import start_poses


def warm_sensing(world: World, robot: RobotModel) -> np.ndarray:
    """Sample start poses (A and B), emulate range/bearing and IR at them once; return the poses in A (n, 3)."""
    start_poses(world, robot, 0, area="goal")
    poses = start_poses(world, robot, 0)
    emulate_range_bearing(poses, SENSOR_RANGE, world.goal_centre, 0.0, 0.0, 0, 0)
    IrCaster(world, robot).readings(np.ascontiguousarray(poses[:, 0]), np.ascontiguousarray(poses[:, 1]),
                                    poses[:, 2])
    return poses
