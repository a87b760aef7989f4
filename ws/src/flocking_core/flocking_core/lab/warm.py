"""Run the driving planner's numba kernels once, before a node that drives robots reports ready.

Planning (``Repositioner.start``) calls the space-time A* and the path smoothing kernels; on a cold cache
their compilation takes tens of seconds on a busy machine, which no callback may spend (see
``flocking_core.world.warm``). ``warm_drive`` plans and steps one small reposition of ``world``.
"""
from __future__ import annotations

from flocking_core.lab.reposition import Repositioner, RepositionError
from flocking_core.world.layout import RobotModel, World
from flocking_core.world.start import start_poses


def warm_drive(world: World, robot: RobotModel) -> None:
    """Plan the robots of ``world`` from B to their start poses of seed 0 and take one step of the drive.

    A world without a plan from B to A is no error here: its kernels ran while the planner looked for one.
    """
    here = start_poses(world, robot, 0, area="goal")
    there = start_poses(world, robot, 0)
    repositioner = Repositioner(world, robot)
    try:
        repositioner.start(here, there, 0.0)
    except RepositionError:
        return
    repositioner.step(0.1, here)
