"""A ``RunTrial`` goal and a ``SetFailureRate`` request as the core's ``TrialSpec``.

``TrialSpec`` is the one validator of theta, seed and timeout, ``LDParams`` of the LD parameters and
``with_robot_count`` of the world: every rejection's reason is theirs and names the bad field.

A goal comes from anyone on the network, so its world is a shipped world (by name) or a ``.yaml``
file under the trial manager's ``worlds_dir`` (relative paths are taken from there; '' = shipped
worlds only), after symlinks are resolved; a world file's rejection names the field and the rule,
never a value read from the file (``ModelError.public``).
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from flocking_core.checks import ModelError
from flocking_core.ld.params import LDParams
from flocking_core.trial.spec import TrialSpec
from flocking_core.world.layout import World, WorldError, list_worlds, with_robot_count
from flocking_ros.adapter import params_from_msg

NOT_ALLOWED = "world: not a shipped world or a file under worlds_dir"


def allowed_world(name: str, worlds_dir: str) -> tuple[str, str]:
    """Return (the world's name for the record and the simulator, the name or real path to load).

    WorldError ``NOT_ALLOWED`` unless ``name`` is a shipped world or a .yaml/.yml file under ``worlds_dir``.
    """
    if name in list_worlds():
        return name, name
    path = Path(worlds_dir, name) if worlds_dir else None
    if path is None or path.suffix not in (".yaml", ".yml"):
        raise WorldError(NOT_ALLOWED)
    real, root = os.path.realpath(path), os.path.realpath(worlds_dir)
    if os.path.commonpath([real, root]) != root or real == root:
        raise WorldError(NOT_ALLOWED)
    return os.path.abspath(path), real


def spec_from_goal(goal: Any, default_world: str, robots: int, worlds_dir: str = "") -> tuple[TrialSpec, World, str]:
    """Return the trial spec, world and world name of a ``RunTrial`` goal.

    An empty ``goal.world`` means ``default_world``; either must be allowed (``allowed_world``).
    ``robots`` (0 = the world's own count) resizes the world to the graph's robots. A ``goal.timeout``
    of 0 means TrialSpec's default (600 s); without ``use_parameters`` the spec carries the default LD
    parameters (the caller replaces them with the LD nodes' own). Raises ValueError (WorldError,
    ParameterError, SpecError) or OSError (a world file that cannot be looked at).
    """
    name, path = allowed_world(goal.world or default_world, worlds_dir)
    try:
        world = with_robot_count(path, robots)
    except ModelError as error:
        raise WorldError(error.public) from None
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
