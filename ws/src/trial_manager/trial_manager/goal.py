"""A ``RunTrial`` goal and a ``SetFailureRate`` request as the core's ``TrialSpec``.

``TrialSpec`` is the one validator of theta, seed and timeout, ``LDParams`` of the LD parameters and
``with_robot_count`` of the world: every rejection's reason is theirs and names the bad field.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from flocking_core.ld.params import LDParams
from flocking_core.trial.spec import TrialSpec
from flocking_core.world.layout import World, with_robot_count
from flocking_ros.adapter import params_from_msg


def spec_from_goal(goal: Any, default_world: str, robots: int) -> tuple[TrialSpec, World, str]:
    """Return the trial spec, world and world name of a ``RunTrial`` goal.

    An empty ``goal.world`` means ``default_world``; ``robots`` (0 = the world's own count) resizes
    the world to the graph's robots. A ``goal.timeout`` of 0 means TrialSpec's default (600 s);
    without ``use_parameters`` the spec carries the default LD parameters (the caller replaces them
    with the LD nodes' own). Raises ValueError (WorldError, ParameterError, SpecError) or OSError.
    """
    name = goal.world or default_world
    world = with_robot_count(name, robots)
    params = params_from_msg(goal.parameters) if goal.use_parameters else LDParams.default()
    spec = TrialSpec(params=params, theta=float(goal.theta), seed=int(goal.seed))
    if goal.timeout != 0.0:
        spec = dataclasses.replace(spec, timeout=float(goal.timeout))
    return spec, world, name


class NoTrialRunning(ValueError):
    """A request that acts on the running trial came while none runs."""


def with_failure_rate(spec: TrialSpec | None, theta: float) -> TrialSpec:
    """Return the running trial's spec ``spec`` with failure rate ``theta`` (per robot per failure period).

    Raises SpecError when theta is out of [0, 1] or not finite (checked first, also with no trial),
    then NoTrialRunning when ``spec`` is None: each goal carries its own theta.
    """
    changed = dataclasses.replace(spec or TrialSpec(), theta=float(theta))
    if spec is None:
        raise NoTrialRunning("no trial is running: a goal carries its own theta, "
                             "set_failure_rate changes the running trial's")
    return changed
