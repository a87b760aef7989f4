"""Compile every numba kernel the project's commands call into numba's cache: ``python -m flock_bringup.warm``.

``scripts/warm.sh`` runs it at setup (once per kernel sources, into the cache ``scripts/env.sh`` uses), so that
the first ``flock trial``, ``flock run-trial`` or driven trial loads machine code instead of compiling it. The
nodes still run their own kernels once before they report ready (``flocking_core.world.warm`` and the modules
it names); this fills the cache they load from. Two processes share the work (the batch engine's kernel is
the biggest one). Exit status 0, or 1 with the failing part named.
"""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

PARTS = ("engine", "nodes")
DRIVE_ROBOTS = 4  # robots of the warm drive (the planner's kernels do not depend on the count)


def warm_engine() -> None:
    """Compile the batch engine (``flock trial``, the optimiser): one short trial."""
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    BatchEngine("obs1").run([TrialSpec(seed=1, timeout=2.0)])


def warm_nodes() -> None:
    """Compile what the nodes run: both backends and the sensing, the book, driving, the robot, the camera."""
    from flocking_core.lab.warm import warm_drive
    from flocking_core.ld.controller import RobotController
    from flocking_core.ld.law import RANGE_BEARING_CONTROLLERS
    from flocking_core.ld.params import LDParams
    from flocking_core.physics import BACKENDS
    from flocking_core.physics.warm import warm_backend
    from flocking_core.trial.book import warm_book
    from flocking_core.vision.camera import CameraModel
    from flocking_core.vision.render import RenderConfig, Renderer
    from flocking_core.world.layout import load_robot, load_world, with_robot_count
    from flocking_core.world.start import start_poses

    world, robot = load_world("obs1"), load_robot("moorebot")
    for backend in BACKENDS:
        warm_backend(backend, world, robot, 0.1)
    poses = start_poses(world, robot, 0)
    warm_book(world, poses, 0.1)
    warm_drive(with_robot_count(world, DRIVE_ROBOTS), robot)
    ir = np.full(len(robot.ir_angles), robot.ir_max_range)
    for name in RANGE_BEARING_CONTROLLERS:  # as ld_flocking.node does at start-up
        RobotController(robot, name).command(LDParams.default().as_array(), np.ones(1), np.ones(1), np.zeros(1),
                                             1.0, 0.0, ir, (0.0, 0.0, 0.0))
    camera = CameraModel.default(world.arena_side, 64, 48, 3.0, 4.5, k1=-0.1)
    renderer = Renderer(world, robot, camera, RenderConfig(drop_probability=0.01))  # drops draw a random number
    renderer.render(poses, np.zeros_like(poses), frame=0)


def main(argv: list[str] | None = None) -> int:
    """Warm ``argv`` (parts, default all: the engine in a second process); 0, or 1 naming the failed part."""
    parts = list(argv if argv is not None else sys.argv[1:]) or list(PARTS)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        print(f"flock_bringup.warm: unknown part(s) {', '.join(unknown)} (known: {', '.join(PARTS)})", file=sys.stderr)
        return 2
    start = time.perf_counter()
    others = [subprocess.Popen([sys.executable, "-m", "flock_bringup.warm", part]) for part in parts[1:]]
    failed = [] if _run(parts[0]) else [parts[0]]
    failed += [part for part, child in zip(parts[1:], others) if child.wait() != 0]
    if failed:
        print(f"flock_bringup.warm: warming {', '.join(failed)} failed", file=sys.stderr)
        return 1
    if len(parts) > 1:
        print(f"[setup]   numba kernels compiled or loaded in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


def _run(part: str) -> bool:
    try:
        (warm_engine if part == "engine" else warm_nodes)()
    except Exception as error:  # reported by name; the traceback helps whoever fixes it
        import traceback

        traceback.print_exc()
        print(f"flock_bringup.warm: {part}: {error}", file=sys.stderr)
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
