"""Where trials run: in-process or local worker processes (a Ray cluster: ``ray_backend``; the choice: ``placement``).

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
import math
import multiprocessing
import os
from collections import deque
from typing import Any, Callable, Deque, Dict, Iterable, List, Optional, Sequence, Set, Tuple

from .keys import EngineRow, engine_row

__all__ = [
    "Evaluate",
    "engine_evaluate",
    "lane_engine_evaluate",
    "load_evaluator",
    "Backend",
    "InlineBackend",
    "ProcessBackend",
    "BackendError",
    "split_chunks",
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


def lane_engine_evaluate(world_name: str, specs: List[Any]) -> List[Any]:
    """:func:`engine_evaluate` on the lane engine (``BatchEngine(exact=False)``: the same results in distribution).

    ``flock optimize --evaluator flocking_core.optimize.backends:lane_engine_evaluate``; use a store of its own.
    """
    key = world_name + "@lanes"
    engine = _ENGINES.get(key)
    if engine is None:
        from flocking_core.trial.engine import BatchEngine

        engine = _ENGINES[key] = BatchEngine(world_name, exact=False)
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


def split_chunks(reqs: Sequence[Any], chunk_size: int, workers: int) -> List[Tuple[str, List[Any]]]:
    """Cut trial requests into chunks of one world each: (world, requests) in request order.

    At most ``chunk_size`` each, and at least one per worker when there is enough work. With
    several workers a run's requests stay in one chunk where the sizes allow: the run then advances
    as soon as that chunk is back, while the other workers still compute (no batch-wide barrier).
    """
    by_world: Dict[str, List[Any]] = {}
    for r in reqs:
        by_world.setdefault(r.world, []).append(r)
    out: List[Tuple[str, List[Any]]] = []
    for world, items in by_world.items():
        n_chunks = max(math.ceil(len(items) / chunk_size), min(workers, len(items)))
        size = math.ceil(len(items) / n_chunks)
        groups: Dict[Tuple[str, int, str], List[Any]] = {}
        for r in items:
            groups.setdefault((r.key.condition, r.key.run, r.key.method), []).append(r)
        if n_chunks == 1 or len(groups) < n_chunks or max(map(len, groups.values())) > size:
            out.extend((world, items[i:i + size]) for i in range(0, len(items), size))
            continue
        chunk: List[Any] = []
        for group in groups.values():
            if chunk and len(chunk) + len(group) > size:
                out.append((world, chunk))
                chunk = []
            chunk.extend(group)
        out.append((world, chunk))
    return out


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
