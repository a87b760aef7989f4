"""A test evaluator that holds its ``flock optimize`` run mid-way until the test lets it go.

``hold(world, specs)``: the synthetic evaluator of ``test_optimize_synthetic``, but its first call
creates ``$FLOCK_TEST_HOLD/started`` and every call waits (at most 120 s) for
``$FLOCK_TEST_HOLD/release``. Events, not sleeps: the test waits on ``started``, and the run goes on
when the test creates ``release``.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from test_optimize_synthetic import evaluate  # type: ignore[import-not-found]  # on PYTHONPATH (the test's env)


def hold(world_name: str, specs: Any) -> Any:
    folder = Path(os.environ["FLOCK_TEST_HOLD"])
    (folder / "started").touch()
    deadline = time.monotonic() + 120.0
    while not (folder / "release").exists():
        if time.monotonic() > deadline:
            raise TimeoutError("the test never released the held run")
        time.sleep(0.01)
    return evaluate(world_name, specs)
