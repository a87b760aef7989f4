"""Where an experiment's trials run, as ``flock optimize --workers K`` / ``--ray ADDRESS`` choose.

``make_backend``: a Ray cluster (``ray_backend``) when an address is given, else K local worker
processes (K > 1), else this process (``backends``). Every choice gives the same results.
"""

from __future__ import annotations

from typing import Optional

from .backends import Backend, BackendError, Evaluate, InlineBackend, ProcessBackend

__all__ = ["make_backend"]


def make_backend(evaluate: Evaluate, workers: int = 1, ray_address: Optional[str] = None) -> Backend:
    """Ray when ``ray_address`` is given, else K local processes (K > 1), else in-process."""
    if ray_address:
        from .ray_backend import RayBackend

        return RayBackend(evaluate, ray_address)
    if workers < 1:
        raise BackendError(f"--workers must be >= 1, got {workers}")
    if workers == 1:
        return InlineBackend(evaluate)
    return ProcessBackend(evaluate, workers)
