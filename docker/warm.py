"""Compile the numba kernels into the image's cache (NUMBA_CACHE_DIR) at build time.

Runs one short trial on the batch engine and one through a single-process ROS graph per physics backend
(loopback only, a domain of its own), so that the simulator, the LD nodes and the trial manager of every
container load machine code instead of compiling it when they start.
"""
from __future__ import annotations

import os
import subprocess
import sys


def main() -> int:
    """Run the warm-up trials; return 0, or the failing command's status."""
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    BatchEngine("obs1").run([TrialSpec(seed=1, timeout=2.0)])
    env = dict(os.environ, ROS_DOMAIN_ID="231", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("FLOCK_HEALTH_FILE", None)
    for backend in ("batch", "pybullet"):
        command = [sys.executable, "-m", "flock_cli", "run-trial", "--bring-up", "--world", "obs1", "--theta",
                   "0.005", "--timeout", "3", "--seed", "1", "--backend", backend]
        done = subprocess.run(command, env=env, timeout=300)
        if done.returncode != 0:
            return done.returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
