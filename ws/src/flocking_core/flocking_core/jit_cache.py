"""Keep numba's on-disk cache honest across modules.

numba keys a cached kernel on its own source file only: when a helper it inlines from another
module changes, the stale machine code would be loaded. Every kernel module of the project is
listed here; the cache lives in a folder named after a hash of all of them, so any change to any
kernel source starts a fresh cache. Call ``configure()`` before a kernel module is imported (each
package's ``__init__`` does). ``scripts/warm.sh`` fills that folder at setup (``flock_bringup.warm``) and stamps it
(``WARM_STAMP``, ``warm_key``); this file imports nothing of the project, so the script can load it alone.
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

BASE_VARIABLE = "LD_FLOCKING_NUMBA_BASE"  # the base folder once configure() pointed $NUMBA_CACHE_DIR at a hash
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
    "flocking_core.trial.records",
    "flocking_core.trial.commands",
    "flocking_core.trial.kernel",
    "flocking_core.trial.engine",
    "flocking_core.lab.astar",
    "flocking_core.lab.smooth",
)

_configured = False
WARM_STAMP = ".warmed"  # in the cache folder: what scripts/warm.sh compiled it for (see ``warm_key``)


def _module_file(name: str) -> Path:
    """Return the file of the kernel module ``name``, beside this one (nothing is imported)."""
    return Path(__file__).resolve().parent.joinpath(*name.split(".")[1:]).with_suffix(".py")


def kernel_files() -> list[Path]:
    """Return the source file of every kernel module."""
    return [path for path in map(_module_file, KERNEL_MODULES) if path.is_file()]


def _source_hash() -> str:
    digest = hashlib.sha256()
    for name in KERNEL_MODULES:
        path = _module_file(name)
        if path.is_file():
            digest.update(name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_folder() -> Path:
    """Return numba's cache folder: <base>/<hash of every kernel source>.

    The base is $NUMBA_CACHE_DIR or ~/.cache/ld-flocking/numba.
    """
    return Path(cache_base()) / _source_hash()


def cache_base() -> str:
    """Return the folder the hashed cache folders live in: $NUMBA_CACHE_DIR or ~/.cache/ld-flocking/numba.

    ``configure`` points $NUMBA_CACHE_DIR itself at the hashed folder and keeps the base in $BASE_VARIABLE,
    which therefore wins (a child process gets the same folder, not one nested in it).
    """
    return (os.environ.get(BASE_VARIABLE) or os.environ.get("NUMBA_CACHE_DIR")
            or str(Path.home() / ".cache" / "ld-flocking" / "numba"))


def warm_key() -> str:
    """Return what a warm cache folder is filled for: each kernel file's size and time (numba recompiles on changes)."""
    lines = []
    for name in KERNEL_MODULES:
        path = _module_file(name)
        if path.is_file():
            stat = path.stat()
            lines.append(f"{name} {stat.st_size} {stat.st_mtime_ns}")
    return "\n".join(lines) + "\n"


def configure() -> None:
    """Point numba's cache at ``cache_folder()``; call it before a kernel module is imported.

    numba is not imported here (it takes most of a second; ``flock fleet stop`` must not wait for it):
    numba reads $NUMBA_CACHE_DIR when it is first imported, so that is set; if it is loaded already, its
    config is set too.
    """
    global _configured
    if _configured:
        return
    _configured = True
    folder = str(cache_folder())
    os.environ[BASE_VARIABLE] = cache_base()
    os.environ["NUMBA_CACHE_DIR"] = folder
    numba = sys.modules.get("numba")
    if numba is not None:
        setattr(numba.config, "CACHE_DIR", folder)  # numba.config is untyped
