"""Trials on a Ray cluster: a local instance, or a cluster of hosts started with ``ray start``.

Every chunk is one Ray task of one CPU running the engine on one thread (``NUMBA_NUM_THREADS=1``),
so a host started with ``--num-cpus K`` runs K chunks at once. The code reaches the workers through
the job's runtime environment: this process's import path as ``PYTHONPATH`` (the hosts need the
checkout, or our image, at the same path) and the numba cache folder (``NUMBA_CACHE_DIR``,
``LD_FLOCKING_NUMBA_BASE``), so workers of a warmed host load the compiled kernels.

Lost chunks: a task whose worker process or host dies is retried by Ray (``TASK_RETRIES``); when
Ray gives up with a system error (worker crashed, node died, object lost), the chunk is submitted
again, up to ``resubmits`` times, and runs once the cluster has a CPU again (a restarted or new
host). A chunk's rows reach the store only when its future resolves in the runner, once, and a
trial's result depends only on its seed: a killed host loses no trial and duplicates none.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import sys
from typing import Any, Dict, Iterable, List, Optional, Set, Tuple

from .backends import Backend, BackendError, Evaluate, eval_chunk

__all__ = ["RayBackend", "TASK_RETRIES", "RESUBMITS"]

TASK_RETRIES = 3  # Ray's own retries of a task whose worker or node died
RESUBMITS = 5  # further submissions of a chunk once Ray gave up on it

Chunk = Tuple[str, List[Any], int]  # (world, specs, resubmissions left)


def worker_environment() -> Dict[str, str]:
    """Return the environment variables a Ray worker needs: import path, numba cache, one engine thread."""
    prefixes = tuple({sys.prefix, sys.base_prefix, sys.exec_prefix})
    path: List[str] = []
    for p in [*os.environ.get("PYTHONPATH", "").split(os.pathsep), *sys.path]:
        p = os.path.abspath(p) if p else p
        if p and p not in path and os.path.isdir(p) and not p.startswith(prefixes):
            path.append(p)
    env = {"PYTHONPATH": os.pathsep.join(path), "NUMBA_NUM_THREADS": "1"}
    for name in ("NUMBA_CACHE_DIR", "LD_FLOCKING_NUMBA_BASE"):
        if os.environ.get(name):
            env[name] = os.environ[name]
    return env


class RayBackend(Backend):
    """A Ray cluster; see the module docstring.

    ``address`` is "auto" (join a running cluster, else start a local one), "local" (always start a
    local instance of ``num_cpus`` CPUs) or a cluster address (HOST:PORT of the head's GCS, or ray://...).
    ``lost`` counts the chunks submitted again after Ray gave up on them.
    """

    def __init__(self, evaluate: Evaluate, address: str, num_cpus: Optional[int] = None,
                 resubmits: int = RESUBMITS) -> None:
        try:
            import ray
        except ImportError as err:
            raise BackendError(f"--ray needs the ray package: {err}") from None
        self.ray = ray
        self._started = False
        if not ray.is_initialized():
            _connect(ray, address, num_cpus)
            self._started = True
        self.evaluate, self.resubmits, self.lost = evaluate, int(resubmits), 0
        self._remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(eval_chunk)
        self._tasks: Dict[cf.Future, Tuple[cf.Future, Chunk]] = {}  # runner's future -> (Ray's, chunk)
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def submit(self, world: str, specs: List[Any]) -> cf.Future:
        """Send ``specs`` to a Ray task; the future resolves to their rows (after resubmissions, if any)."""
        outer: cf.Future = cf.Future()
        self._tasks[outer] = (self._remote.remote(self.evaluate, world, specs).future(), (world, specs, self.resubmits))
        return outer

    def wait(self, futures: Iterable[cf.Future]) -> Set[cf.Future]:
        """Block until one of ``futures`` is done (a lost chunk is submitted again meanwhile); return the done ones."""
        futures = set(futures)
        while True:
            done = {f for f in futures if f.done()}
            if done:
                return done
            inner = {self._tasks[f][0]: f for f in futures if f in self._tasks}
            if not inner:
                raise RuntimeError("RayBackend.wait called with no submitted chunk")
            finished, _ = cf.wait(list(inner), return_when=cf.FIRST_COMPLETED)
            for task in finished:
                self._land(inner[task], task)

    def _land(self, outer: cf.Future, task: cf.Future) -> None:
        """Resolve ``outer`` from its finished Ray task, or submit the chunk again if Ray lost it."""
        _, (world, specs, left) = self._tasks.pop(outer)
        error = task.exception()
        if error is None:
            outer.set_result(task.result())
        elif left > 0 and self._is_lost(error):
            self.lost += 1
            again = self._remote.remote(self.evaluate, world, specs).future()
            self._tasks[outer] = (again, (world, specs, left - 1))
        else:
            outer.set_exception(error)

    def _is_lost(self, error: BaseException) -> bool:
        """Tell whether ``error`` says the chunk's worker, node or result went away (not an error of the trials)."""
        exc = self.ray.exceptions
        lost = tuple(getattr(exc, name) for name in ("WorkerCrashedError", "NodeDiedError", "ObjectLostError",
                                                     "OwnerDiedError", "LocalRayletDiedError", "RaySystemError")
                     if hasattr(exc, name))
        return isinstance(error, lost) and not isinstance(error, exc.RayTaskError)

    def close(self) -> None:
        """Cancel what is still queued; shut Ray down if this backend started it."""
        for task, _ in self._tasks.values():
            task.cancel()
        self._tasks.clear()
        if self._started:
            self.ray.shutdown()

    def describe(self) -> str:
        """Return the cluster's CPU count."""
        return f"Ray ({self.workers} CPUs)"


def _connect(ray: Any, address: str, num_cpus: Optional[int]) -> None:
    """``ray.init`` for ``address`` ("local", "auto" or a cluster address) with the workers' environment."""
    kwargs: Dict[str, Any] = {"ignore_reinit_error": True, "logging_level": "ERROR", "include_dashboard": False,
                              "log_to_driver": False, "runtime_env": {"env_vars": worker_environment()}}
    try:
        if address == "local":
            ray.init(address="local", num_cpus=num_cpus, **kwargs)
        elif address == "auto":
            try:
                ray.init(address="auto", **kwargs)
            except (ConnectionError, RuntimeError, ValueError):
                ray.init(address="local", num_cpus=num_cpus, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except Exception as err:
        raise BackendError(f"cannot connect to Ray at {address!r}: {err}") from None
