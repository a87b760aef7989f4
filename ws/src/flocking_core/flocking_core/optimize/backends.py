"""Where trials run: in-process, local worker processes, or a Ray cluster.

An *evaluate* function ``evaluate(world_name, specs) -> list[TrialResult-like]`` runs a list of
``TrialSpec`` on one world; the default, :func:`engine_evaluate`, uses the batch engine (one
engine per world and process, cached). A backend runs chunks of specs through it and returns
futures of result rows. Every backend gives the same rows for the same specs: a trial's result
depends only on its spec.
"""

from __future__ import annotations

import abc
import concurrent.futures as cf
import importlib
import multiprocessing
import os
from collections import deque
from typing import Any, Callable, Deque, Dict, Iterable, List, Optional, Sequence, Set, Tuple

from .keys import EngineRow, engine_row

__all__ = [
    "Evaluate",
    "engine_evaluate",
    "load_evaluator",
    "Backend",
    "InlineBackend",
    "ProcessBackend",
    "RayBackend",
    "make_backend",
    "BackendError",
]

Evaluate = Callable[[str, List[Any]], Sequence[Any]]

_ENGINES: Dict[str, Any] = {}


class BackendError(RuntimeError):
    """A backend could not start (e.g. no Ray cluster at the address)."""


def engine_evaluate(world_name: str, specs: List[Any]) -> List[Any]:
    """Run ``specs`` on the batch engine of world ``world_name`` (engine cached per process)."""
    engine = _ENGINES.get(world_name)
    if engine is None:
        from flocking_core.trial.engine import BatchEngine

        engine = _ENGINES[world_name] = BatchEngine(world_name)
    return engine.run(list(specs))


def load_evaluator(spec: Optional[str]) -> Evaluate:
    """``None`` -> :func:`engine_evaluate`; ``"package.module:function"`` -> that function."""
    if spec is None:
        return engine_evaluate
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise BackendError(f"--evaluator must look like package.module:function, got {spec!r}")
    try:
        fn = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise BackendError(f"cannot load evaluator {spec!r}: {err}") from None
    if not callable(fn):
        raise BackendError(f"evaluator {spec!r} is not callable")
    return fn


def eval_chunk(evaluate: Evaluate, world: str, specs: List[Any]) -> List[EngineRow]:
    """Evaluate one chunk and reduce the results to rows (picklable, small; the runner applies the cost rule)."""
    results = list(evaluate(world, specs))
    if len(results) != len(specs):
        raise RuntimeError(f"evaluate returned {len(results)} results for {len(specs)} trials")
    return [engine_row(r) for r in results]


class Backend(abc.ABC):
    """Runs chunks of specs; ``submit`` returns a future of result rows, ``wait`` some done ones."""

    workers = 1

    @abc.abstractmethod
    def submit(self, world: str, specs: List[Any]) -> cf.Future:
        """Start evaluating ``specs`` of ``world``; the future resolves to their result rows."""

    def wait(self, futures: Iterable[cf.Future]) -> Set[cf.Future]:
        """Block until at least one of ``futures`` is done; return the done ones."""
        done, _ = cf.wait(list(futures), return_when=cf.FIRST_COMPLETED)
        return set(done)

    def close(self) -> None:
        """Release workers."""

    def describe(self) -> str:
        """Return a short description for progress lines."""
        return type(self).__name__


class InlineBackend(Backend):
    """In this process, one chunk at a time (the engine itself is multi-threaded)."""

    def __init__(self, evaluate: Evaluate) -> None:
        self.evaluate = evaluate
        self._queue: Deque[Tuple[cf.Future, str, List[Any]]] = deque()

    def submit(self, world: str, specs: List[Any]) -> cf.Future:
        """Queue ``specs``; they run when ``wait`` is called with their future."""
        fut: cf.Future = cf.Future()
        self._queue.append((fut, world, specs))
        return fut

    def wait(self, futures: Iterable[cf.Future]) -> Set[cf.Future]:
        """Return the done ones of ``futures``, or run the oldest queued chunk among them."""
        futures = set(futures)
        done = {f for f in futures if f.done()}
        if done:
            return done
        while self._queue:
            fut, world, specs = self._queue.popleft()
            if fut not in futures:
                continue
            try:
                fut.set_result(eval_chunk(self.evaluate, world, specs))
            except BaseException as err:  # surfaced by fut.result() in the runner
                fut.set_exception(err)
            return {fut}
        raise RuntimeError("InlineBackend.wait called with no queued work")

    def describe(self) -> str:
        """Return "in-process"."""
        return "in-process"


def _worker_init(threads: int) -> None:
    """Limit each worker's numba threads so K workers share the cores."""
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))


class ProcessBackend(Backend):
    """K local worker processes (spawned), each with its own cached engines."""

    def __init__(self, evaluate: Evaluate, workers: int) -> None:
        self.evaluate, self.workers = evaluate, int(workers)
        threads = max(1, (os.cpu_count() or 1) // self.workers)
        self.pool = cf.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(threads,),
        )

    def submit(self, world: str, specs: List[Any]) -> cf.Future:
        """Send ``specs`` to a worker process."""
        return self.pool.submit(eval_chunk, self.evaluate, world, specs)

    def close(self) -> None:
        """Stop the worker processes (queued chunks are cancelled)."""
        self.pool.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        """Return the number of worker processes."""
        return f"{self.workers} local worker processes"


class RayBackend(Backend):
    """A Ray cluster.

    ``address`` is "auto" (join a running cluster, else start a local one), "local" (always start a
    local instance) or a cluster address (host:port / ray://...).
    """

    def __init__(self, evaluate: Evaluate, address: str, num_cpus: Optional[int] = None) -> None:
        try:
            import ray
        except ImportError as err:
            raise BackendError(f"--ray needs the ray package: {err}") from None
        self.ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: Dict[str, Any] = {"ignore_reinit_error": True, "logging_level": "ERROR",
                                      "include_dashboard": False, "log_to_driver": False}
            env = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in _python_path() if p)}}
            try:
                if address == "local":
                    ray.init(num_cpus=num_cpus, runtime_env=env, **kwargs)
                elif address == "auto":
                    try:
                        ray.init(address="auto", runtime_env=env, **kwargs)
                    except (ConnectionError, RuntimeError, ValueError):
                        ray.init(num_cpus=num_cpus, runtime_env=env, **kwargs)
                else:
                    ray.init(address=address, runtime_env=env, **kwargs)
            except Exception as err:
                raise BackendError(f"cannot connect to Ray at {address!r}: {err}") from None
            self._started = True
        self.evaluate = evaluate
        self._remote = ray.remote(eval_chunk)
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def submit(self, world: str, specs: List[Any]) -> cf.Future:
        """Send ``specs`` to a Ray task."""
        return self._remote.remote(self.evaluate, world, specs).future()

    def close(self) -> None:
        """Shut Ray down if this backend started it."""
        if self._started:
            self.ray.shutdown()

    def describe(self) -> str:
        """Return the cluster's CPU count."""
        return f"Ray ({self.workers} CPUs)"


def _python_path() -> List[str]:
    """Return this process's import path minus the interpreter's own folders (for Ray workers)."""
    import sys

    prefixes = tuple({sys.prefix, sys.base_prefix, sys.exec_prefix})
    seen: List[str] = []
    for p in [*os.environ.get("PYTHONPATH", "").split(os.pathsep), *sys.path]:
        p = os.path.abspath(p) if p else p
        if p and p not in seen and os.path.isdir(p) and not p.startswith(prefixes):
            seen.append(p)
    return seen


def make_backend(evaluate: Evaluate, workers: int = 1, ray_address: Optional[str] = None) -> Backend:
    """Ray when ``ray_address`` is given, else K local processes (K > 1), else in-process."""
    if ray_address:
        return RayBackend(evaluate, ray_address)
    if workers < 1:
        raise BackendError(f"--workers must be >= 1, got {workers}")
    if workers == 1:
        return InlineBackend(evaluate)
    return ProcessBackend(evaluate, workers)
