"""The warm-ups compile what the real calls need: afterwards, running them compiles nothing more.

In a fresh process (nothing compiled yet; kernels load from the cache when it is warm): the warm-ups the nodes
run before they report ready (``world.warm``, ``physics.warm``, ``trial.book.warm_book``, ``lab.warm``, the LD
node's first controller call),
then a stepped trial on each backend, a trial book, a drive plan and the robot's controller as the nodes call
them. No numba dispatcher of the project may gain a signature after the warm-ups: a new one would be a
compilation inside a ROS callback.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent('''
    import importlib, numpy as np
    from numba.core.dispatcher import Dispatcher
    from flocking_core.jit_cache import KERNEL_MODULES
    from flocking_core.lab.warm import warm_drive
    from flocking_core.physics.warm import warm_backend
    from flocking_core.trial.book import warm_book
    from flocking_core.world.layout import load_robot, load_world, with_robot_count
    from flocking_core.world.start import start_poses

    def signatures():
        out = {}
        for name in KERNEL_MODULES:
            module = importlib.import_module(name)
            for attr, value in vars(module).items():
                if isinstance(value, Dispatcher) and value.py_func.__module__ == name:
                    out[f"{name}.{attr}"] = len(value.signatures)
        return out

    world, robot = load_world("obs1"), load_robot("moorebot")
    for backend in ("batch", "pybullet"):
        warm_backend(backend, world, robot, 0.1)
    warm_book(world, start_poses(world, robot, 0), 0.1)
    few = with_robot_count(world, 4)
    warm_drive(few, robot)
    from flocking_core.ld.controller import RobotController
    from flocking_core.ld.params import LDParams
    ir = np.full(len(robot.ir_angles), robot.ir_max_range)  # as ld_flocking.node warms its controller
    RobotController(robot, "ld").command(LDParams.default().as_array(), np.ones(1), np.ones(1), np.zeros(1), 1.0,
                                         0.0, ir, (0.0, 0.0, 0.0))
    before = signatures()

    from flocking_core.lab.reposition import Repositioner
    from flocking_core.trial.book import TrialBook
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.trial.stepper import run_stepped_trial
    for backend in ("batch", "pybullet"):
        run_stepped_trial(TrialSpec(seed=3, theta=0.2, timeout=2.0, range_noise=0.01), world, backend)
    spec = TrialSpec(seed=5, theta=0.3, timeout=3.0)
    book = TrialBook(world, spec, 0.1)
    poses = start_poses(world, robot, 5)
    book.mark_start(poses)
    for _ in range(3):
        book.begin_cycle(poses)
        book.end_cycle(poses, poses + 0.01)
    book.result()
    drive = Repositioner(few, robot)
    drive.start(start_poses(few, robot, 7, area="goal"), start_poses(few, robot, 7), 1.0)
    drive.step(1.1, start_poses(few, robot, 7, area="goal"))
    after = signatures()
    grown = sorted(name for name, count in after.items() if count > before.get(name, 0))
    print("GROWN", grown)
''')


def test_nothing_compiles_after_the_warm_ups() -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "GROWN []" in done.stdout, done.stdout + done.stderr[-2000:]
