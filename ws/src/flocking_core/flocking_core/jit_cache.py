"""Keep numba's on-disk cache honest across modules.

numba keys a cached kernel on its own source file only: when a helper it inlines from another
module changes, the stale machine code would be loaded. Every kernel module of the project is
listed here; the cache lives in a folder named after a hash of all of them, so any change to any
kernel source starts a fresh cache. Call ``configure()`` before a kernel module is imported (each
package's ``__init__`` does).
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

KERNEL_MODULES = (
    "flocking_core.rng",
    "flocking_core.ld.params",
    "flocking_core.ld.law",
    "flocking_core.ld.controller",
    "flocking_core.world.cells",
    "flocking_core.world.start",
    "flocking_core.world.geometry",
    "flocking_core.world.sensing",
    "flocking_core.world.kinematics",
    "flocking_core.world.cell_sensing",
    "flocking_core.world.cell_contacts",
    "flocking_core.trial.task",
    "flocking_core.trial.loop",
    "flocking_core.trial.commands",
    "flocking_core.trial.kernel",
    "flocking_core.trial.engine",
    "flocking_core.lab.astar",
    "flocking_core.lab.smooth",
)

_configured = False


def _source_hash() -> str:
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        try:
            spec = importlib.util.find_spec(name)
        except ModuleNotFoundError:
            spec = None
        if spec is None or spec.origin is None:
            continue
        digest.update(name.encode())
        digest.update(Path(spec.origin).read_bytes())
    return digest.hexdigest()[:16]


def configure() -> None:
    """Point numba's cache at <base>/<hash of every kernel source>.

    The base is $NUMBA_CACHE_DIR or ~/.cache/ld-flocking/numba.
    """
    global _configured
    if _configured:
        return
    _configured = True
    import numba

    base = os.environ.get("NUMBA_CACHE_DIR") or str(Path.home() / ".cache" / "ld-flocking" / "numba")
    setattr(numba.config, "CACHE_DIR", str(Path(base) / _source_hash()))  # numba.config is untyped
