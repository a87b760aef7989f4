"""The trial manager's numba kernels, run once before it reports ready (``flocking_core.world.warm``).

A trial's first frame runs the task rules (``TrialBook``, twice: the scored book and the true one), a driven
start samples start poses and plans (``flocking_core.lab``). Compiling them there (tens of seconds on a cold
cache) or even loading them (numba's start-up, about a second on a busy machine) would block the executor
in a callback; ``warm_kernels`` does it in the constructor, before the action server exists.
"""
from __future__ import annotations

from typing import Any

from flocking_core.lab.warm import warm_drive
from flocking_core.trial.book import warm_book
from flocking_core.world.layout import load_robot, with_robot_count
from flocking_core.world.start import start_poses


def warm_kernels(node: Any, robots: int) -> None:
    """Run the kernels of a trial of ``node`` (the trial manager) on its default world with ``robots`` robots."""
    world = with_robot_count(str(node.get_parameter("world").value), robots)
    robot = load_robot(str(node.get_parameter("robot_model").value))
    warm_book(world, start_poses(world, robot, 0), float(node.get_parameter("dt").value))
    if str(node.get_parameter("reposition").value) == "drive":
        warm_drive(world, robot)
