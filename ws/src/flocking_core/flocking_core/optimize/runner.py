"""The experiment runner: every (condition, run) optimiser of an experiment at once.

It repeatedly gathers every run's pending trials into batches per world (so many runs share one
engine call), evaluates them on a backend, writes each finished chunk to the results store, and
tells the runs. On start it replays stored results: a run's asked trial that is already stored is
told at once and never re-run, so a killed experiment resumed with the same command loses no
finished trial, repeats none (the store rejects duplicates) and ends with the same result.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from flocking_core.jit_cache import KERNEL_MODULES

from .backends import Backend, InlineBackend, split_chunks
from .baselines import BaselineRun
from .escape import racing_run
from .experiment import Experiment, select
from .keys import EngineRow, TrialRequest, charged_row
from .optimizer import OptimisationRun, RacingRun
from .store import ResultStore, StoreError

__all__ = ["ExperimentRunner", "RunnerStats", "run_experiment", "code_fingerprint", "auto_lookahead"]

# Modules whose code determines a trial's result (hashed into each session's fingerprint).
# Every numba kernel module (``jit_cache.KERNEL_MODULES``) and the modules they read data from.
SIM_MODULES = (*KERNEL_MODULES, "flocking_core.ld.params", "flocking_core.world.layout", "flocking_core.trial.spec")


def auto_lookahead(racing_runs: int, most: int = 8) -> int:
    """Return the lookahead for "auto": ceil(8 / racing runs), within [1, 8].

    A lone run asks 8 race iterations at once (~25 % faster, ~3-8 % wasted trials); 8 or more runs
    sharing the engine fill its batches anyway, so they ask one at a time and waste nothing.
    """
    return max(1, min(most, math.ceil(most / max(1, racing_runs))))


def code_fingerprint(modules: Sequence[str] = SIM_MODULES) -> str:
    """SHA-256 (16 hex digits) of the source of the simulation modules (missing ones skipped)."""
    import hashlib
    import importlib.util

    h = hashlib.sha256()
    for name in modules:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is None or not spec.origin or not os.path.isfile(spec.origin):
            continue
        h.update(name.encode())
        with open(spec.origin, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]

JobId = Tuple[str, int, str]  # (condition, run, method)
SUMMARY_S = 2.0  # s between writes of changed run summaries (after every chunk: 28 % of the optimiser's time)


@dataclass
class RunnerStats:
    """Counters of one runner session (trials evaluated here vs replayed from the store)."""

    evaluated: int = 0
    replayed: int = 0
    batches: int = 0
    start: float = field(default_factory=time.time)
    end: Optional[float] = None

    @property
    def wall_s(self) -> float:
        """Seconds of wall time of the session (so far, while it runs)."""
        return (self.end or time.time()) - self.start


class ExperimentRunner:
    """Runs the selected conditions and runs of ``exp`` on ``backend``, storing into ``store``.

    progress: optional callable(runner) called after every finished chunk (the live display).
    chunk_size: most trials per engine call (default: the experiment's runner.chunk_size).
    lookahead: race iterations per block (default: the experiment's runner.lookahead; "auto" there
    means :func:`auto_lookahead` of the number of racing runs selected).
    Neither changes any result.
    """

    def __init__(self, exp: Experiment, store: ResultStore, backend: Optional[Backend] = None,
                 conditions: Optional[Sequence[str]] = None, runs: Optional[int] = None,
                 progress: Optional[Callable[[ExperimentRunner], None]] = None, chunk_size: Optional[int] = None,
                 argv: Sequence[str] = (), lookahead: Optional[int] = None) -> None:
        self.exp = exp
        self.store = store
        self.backend = backend
        self.conditions, self.n_runs = select(exp, conditions, runs)
        self.progress = progress
        self.chunk_size = int(chunk_size or exp.chunk_size)
        self.lookahead = int(lookahead or exp.lookahead) or auto_lookahead(len(self.conditions) * self.n_runs)
        self.argv = list(argv)
        self.stats = RunnerStats()
        self.code_changed = False  # set by run(): earlier sessions ran other simulation code
        self.jobs: Dict[JobId, OptimisationRun] = {}
        self._deferred: Dict[JobId, List[str]] = {}  # racing job -> baseline methods waiting on it
        self._written: Dict[JobId, int] = {}  # summary version last stored
        self._summaries_at = -math.inf  # time.monotonic() of the last write of every changed summary
        self.evaluated_by_job: Dict[JobId, int] = {}
        for cond in self.conditions:
            for run in range(self.n_runs):
                self._add(racing_run(exp, cond, run, self.lookahead))
                if exp.baselines is not None and exp.baselines.applies_to(cond):
                    if exp.baselines.budget == "match":
                        self._deferred[(cond.name, run, "race")] = list(exp.baselines.methods)
                    else:
                        for m in exp.baselines.methods:
                            self._add(BaselineRun(exp, cond, run, m, int(exp.baselines.budget)))

    def _add(self, job: OptimisationRun) -> None:
        jid = (job.condition.name, job.run, job.method)
        self.jobs[jid] = job
        self.evaluated_by_job.setdefault(jid, 0)

    def _spawn_deferred(self, jid: JobId) -> None:
        """Start the "match"-budget baselines of racing run ``jid``, which has finished."""
        methods = self._deferred.pop(jid, None)
        if not methods:
            return
        race = self.jobs[jid]
        assert isinstance(race, RacingRun)
        cps = [rec["cum_race_trials"] for rec in race.cycle_records[1:]]
        for m in methods:
            self._add(BaselineRun(self.exp, race.condition, race.run, m, race.trials_used, cps))

    # ------------------------------------------------------------------ main loop

    def run(self) -> RunnerStats:
        """Run (or resume) to the end; returns this session's counters."""
        if self.backend is None:
            from .backends import engine_evaluate

            self.backend = InlineBackend(engine_evaluate)
        backend = self.backend
        session, stored = self._open_session()
        self.replaying = stored > 0
        self.stats = RunnerStats()
        inflight: Dict[cf.Future, Tuple[str, List[TrialRequest]]] = {}
        inflight_keys: set = set()
        try:
            while True:
                new = self._collect(inflight_keys, stored)
                self._write_summaries()
                self.store.commit()
                for world, reqs in self._chunks(new):
                    fut = backend.submit(world, [r.to_spec() for r in reqs])
                    inflight[fut] = (world, reqs)
                    inflight_keys.update(r.key for r in reqs)
                if not inflight:
                    if all(j.done for j in self.jobs.values()) and not self._deferred:
                        break  # the final summaries are written below
                    raise RuntimeError("optimiser deadlock: runs unfinished but nothing to evaluate (a bug)")
                if self.progress is not None:
                    self.progress(self)
                for fut in backend.wait(inflight):
                    self._absorb(inflight.pop(fut)[1], fut.result(), inflight_keys, session)
        finally:
            for fut in inflight:
                fut.cancel()
            self.stats.end = time.time()
            try:
                self._write_summaries(force=True)
                self.store.touch_session(session, self.stats.evaluated, self.stats.replayed, end=True)
            except Exception:  # never mask the original error
                pass
        if self.progress is not None:
            self.progress(self)
        return self.stats

    def _open_session(self) -> Tuple[int, int]:
        """Register the experiment, start a session; return its id and the selection's stored trials.

        Warns when earlier sessions ran other simulation code (``code_fingerprint``).
        """
        exp, store = self.exp, self.store
        store.register_experiment(exp.name, exp.config_hash(), exp.yaml_text, exp.resolved())
        code = code_fingerprint()
        earlier = {s["code"] for s in store.sessions(exp.name) if s.get("code")}
        self.code_changed = bool(earlier - {code})
        if self.code_changed:
            print(f"flock optimize: warning: {store.path} holds trials of an earlier session that ran other "
                  "simulation code (engine, task, law or world modules changed): resumed results mix code versions",
                  file=sys.stderr)
        session = store.start_session(exp.name, self.argv, code)
        return session, store.count_trials(exp.name, [c.name for c in self.conditions], self.n_runs)

    def _absorb(self, reqs: List[TrialRequest], evaluated: List[EngineRow], inflight_keys: set, session: int) -> None:
        """Store one finished chunk (costs under the experiment's ``timeout_cost``), tell its jobs, record progress."""
        rows = [charged_row(r, self.exp.timeout_cost, req.timeout) for req, r in zip(reqs, evaluated)]
        self.store.add_trials(self.exp.name, zip(reqs, rows), commit=False)
        for req, row in zip(reqs, rows):
            inflight_keys.discard(req.key)
            jid = (req.key.condition, req.key.run, req.key.method)
            self.jobs[jid].tell(req.key, row)
            self.evaluated_by_job[jid] += 1
        self.stats.evaluated += len(reqs)
        self.stats.batches += 1
        self._write_summaries()
        self.store.touch_session(session, self.stats.evaluated, self.stats.replayed, commit=False)
        self.store.commit()
        if self.progress is not None:
            self.progress(self)

    def _collect(self, inflight_keys: set, stored: int) -> List[TrialRequest]:
        """Return every job's asked trials not in flight; stored ones are replayed (told) first.

        Baselines that start when their racing run ends are collected in the same pass.
        """
        new: List[TrialRequest] = []
        seen: set = set()
        while True:
            todo = [jid for jid in self.jobs if jid not in seen]
            if not todo:
                return new
            for jid in todo:
                seen.add(jid)
                job = self.jobs[jid]
                while True:
                    reqs = [r for r in job.ask() if r.key not in inflight_keys]
                    if self.replaying and reqs and self._replay(job, reqs, stored):
                        continue
                    new.extend(reqs)
                    break
                if job.done and jid in self._deferred:
                    self._spawn_deferred(jid)

    def _replay(self, job: OptimisationRun, reqs: List[TrialRequest], stored: int) -> bool:
        """Tell ``job`` the stored results among ``reqs``; True if any were found."""
        found = self.store.lookup(self.exp.name, [r.key.as_str() for r in reqs])
        for r in reqs:
            hit = found.get(r.key.as_str())
            if hit is None:
                continue
            if hit[0] != r.seed:
                raise StoreError(
                    f"stored trial {r.key.as_str()} has seed {hit[0]}, expected {r.seed}: "
                    "the store belongs to another configuration"
                )
            job.tell(r.key, hit[1])
            self.stats.replayed += 1
        if self.stats.replayed >= stored:
            self.replaying = False
        return bool(found)

    def _chunks(self, reqs: List[TrialRequest]) -> List[Tuple[str, List[TrialRequest]]]:
        """Split requests into engine calls (``backends.split_chunks``; results do not depend on the split)."""
        return split_chunks(reqs, self.chunk_size, max(1, getattr(self.backend, "workers", 1)))

    def _write_summaries(self, force: bool = False) -> None:
        """Store the changed summaries: a finished run's at once, the others every SUMMARY_S (or ``force``)."""
        now = time.monotonic()
        due = force or now - self._summaries_at >= SUMMARY_S
        for jid, job in self.jobs.items():
            if self._written.get(jid) != job.version and (due or job.done):
                self.store.put_run(self.exp.name, job.summary(), commit=False)
                self._written[jid] = job.version
        if due:
            self._summaries_at = now

    # ------------------------------------------------------------------ results

    def summaries(self) -> List[dict]:
        """Return the current summary of every job."""
        return [j.summary() for j in self.jobs.values()]


def run_experiment(exp: Experiment, db_path: str, backend: Optional[Backend] = None,
                   conditions: Optional[Sequence[str]] = None, runs: Optional[int] = None,
                   progress: Optional[Callable[[ExperimentRunner], None]] = None, chunk_size: Optional[int] = None,
                   argv: Sequence[str] = (), lookahead: Optional[int] = None) -> ExperimentRunner:
    """Open (or create) the store at ``db_path`` and run or resume the experiment there."""
    with ResultStore(db_path) as store:
        runner = ExperimentRunner(exp, store, backend, conditions, runs, progress, chunk_size, argv, lookahead)
        runner.run()
    return runner
