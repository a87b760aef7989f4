"""One optimisation run of the paper's method (section III-B) as an ask/tell object.

Cycle 0 evaluates a random initial parameter set (``eval_trials`` trials). Each cycle then races
the 8 parameters one after another, in PARAM_NAMES order, the others held at their current values,
and evaluates the resulting set with ``eval_trials`` trials: that evaluation is the cycle's
performance. An evaluation only measures; it feeds no decision, so it is asked together with the
next race (bigger batches, same result).

``ask()`` returns every trial the run is waiting for (asking twice without telling returns the
same requests); ``tell(key, result)`` records one result; the run advances by itself once every
trial a decision needs is in. Results depend only on the keys' seeds, never on telling order.
"""

from __future__ import annotations

import abc
import math
from typing import Any, Dict, Generator, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .experiment import Condition, Experiment
from .keys import ResultRow, TrialKey, TrialRequest, derive_seed, result_row, trial_seed
from .race import Race

__all__ = ["OptimisationRun", "RacingRun", "initial_indices", "eval_stats"]

Block = Dict[TrialKey, TrialRequest]


def initial_indices(experiment_seed: int, run: int, grids: Mapping[str, Sequence[float]]) -> Dict[str, int]:
    """Random initial design-point index per parameter, seeded by (experiment seed, run).

    Shared by every condition (and method) with the same run number, so conditions start from
    paired initial sets.
    """
    from flocking_core.ld.params import PARAM_NAMES

    rng = np.random.default_rng(derive_seed(experiment_seed, "init", run))
    return {name: int(rng.integers(len(grids[name]))) for name in PARAM_NAMES}


def eval_stats(rows: Sequence[ResultRow]) -> dict:
    """Mean/std (ddof=1) of cost C and of T, D, I; completion fraction; mean failures."""
    arr = np.array([r[:4] for r in rows], dtype=np.float64)
    n = len(rows)
    std = arr.std(axis=0, ddof=1) if n > 1 else np.zeros(4)
    return {
        "n": n,
        "mean_C": float(arr[:, 3].mean()),
        "std_C": float(std[3]),
        "mean_T": float(arr[:, 0].mean()),
        "mean_D": float(arr[:, 1].mean()),
        "mean_I": float(arr[:, 2].mean()),
        "completed": float(np.mean([r[4] for r in rows])),
        "failures": float(np.mean([r[5] for r in rows])),
    }


class OptimisationRun(abc.ABC):
    """Shared machinery of racing and baseline runs.

    A sequential main line (a generator of request blocks) plus any number of side evaluations
    that run alongside it.
    """

    method = "base"

    def __init__(self, exp: Experiment, condition: Condition, run: int) -> None:
        from flocking_core.ld.params import PARAM_NAMES

        self.exp, self.condition, self.run = exp, condition, int(run)
        self.param_names: Tuple[str, ...] = tuple(PARAM_NAMES)
        self.grids = {k: tuple(exp.grids[k]) for k in self.param_names}
        self.trials_used = 0  # optimisation trials the method consumed (its budget; evaluations excluded)
        self.trials_told = 0  # optimisation trials evaluated (>= trials_used with race lookahead)
        self.eval_trials_used = 0
        self.evals: Dict[int, dict] = {}  # cycle/checkpoint -> {"params":..., "stats":...}
        self._eval_open: Dict[int, Tuple[Block, Dict[TrialKey, ResultRow], dict]] = {}
        self._block: Block = {}
        self._block_results: Dict[TrialKey, ResultRow] = {}
        self._main: Optional[Generator[Block, Dict[TrialKey, ResultRow], None]] = None
        self._main_done = False
        self.version = 0  # bumps whenever the summary changes

    # ------------------------------------------------------------------ requests

    def _request(self, cycle: int, phase: str, point: int, iteration: int, params: Any,
                 value: float = math.nan) -> TrialRequest:
        key = TrialKey(self.condition.name, self.run, self.method, cycle, phase, point, iteration)
        return TrialRequest(
            key=key,
            seed=trial_seed(self.exp.seed, key),
            world=self.condition.world,
            theta=self.condition.theta,
            timeout=self.exp.timeout,
            controller=self.condition.controller,
            params=params,
            value=float(value),
        )

    def _open_eval(self, cycle: int, params: Any, extra: Optional[dict] = None) -> None:
        """Start an evaluation of ``params`` with eval_trials trials, recorded under ``cycle``."""
        block = {}
        for t in range(self.exp.eval_trials):
            req = self._request(cycle, "eval", -1, t, params)
            block[req.key] = req
        self._eval_open[cycle] = (block, {}, dict(extra or {}))

    # ------------------------------------------------------------------ ask / tell

    def _start(self) -> None:
        if self._main is None:
            self._main = self._mainline()
            self._step(None)

    def _step(self, results: Optional[Dict[TrialKey, ResultRow]]) -> None:
        assert self._main is not None
        try:
            self._block = self._main.send(results) if results is not None else next(self._main)
        except StopIteration:
            self._block, self._main_done = {}, True
        self._block_results = {}
        self.version += 1

    @property
    def done(self) -> bool:
        """True when the main line and every evaluation have finished."""
        self._start()
        return self._main_done and not self._eval_open

    def ask(self) -> List[TrialRequest]:
        """Every trial this run is waiting for."""
        self._start()
        out = [r for k, r in self._block.items() if k not in self._block_results]
        for block, got, _ in self._eval_open.values():
            out.extend(r for k, r in block.items() if k not in got)
        return out

    def tell(self, key: TrialKey, result: Any) -> None:
        """Record the result (TrialResult-like or ResultRow) of an asked trial."""
        self._start()
        row = result if isinstance(result, tuple) else result_row(result)
        if key in self._block:
            if key in self._block_results:
                raise KeyError(f"trial {key.as_str()} was told twice")
            self._block_results[key] = row
            self.trials_told += 1
            if len(self._block_results) == len(self._block):
                self._step(self._block_results)
            return
        if key.phase == "eval" and key.cycle in self._eval_open:
            block, got, extra = self._eval_open[key.cycle]
            if key in block:
                if key in got:
                    raise KeyError(f"trial {key.as_str()} was told twice")
                got[key] = row
                self.eval_trials_used += 1
                if len(got) == len(block):
                    params = next(iter(block.values())).params
                    self.evals[key.cycle] = {
                        "cycle": key.cycle,
                        "params": params.as_dict(),
                        "stats": eval_stats([got[k] for k in sorted(got)]),
                        **extra,
                    }
                    del self._eval_open[key.cycle]
                    self.version += 1
                return
        raise KeyError(f"run {self.condition.name}/{self.run} was not waiting for trial {key.as_str()}")

    # ------------------------------------------------------------------ to override

    @abc.abstractmethod
    def _mainline(self) -> Generator[Block, Dict[TrialKey, ResultRow], None]:
        """Yield the run's sequence of trial blocks (racing cycles, or a baseline's suggestions)."""

    def _summary_head(self) -> dict:
        """Return the fields every run's summary starts with: method, condition, world, run, done."""
        return {
            "method": self.method,
            "condition": self.condition.name,
            "base_condition": self.condition.base_name,
            "world": self.condition.world,
            "theta": self.condition.theta,
            "controller": self.condition.controller,
            "run": self.run,
            "done": self.done,
        }

    @abc.abstractmethod
    def summary(self) -> dict:
        """JSON-ready state of the run (what the store keeps and the report reads)."""

    def best_cost(self) -> float:
        """Lowest evaluated mean cost so far (inf before the first evaluation)."""
        costs = [e["stats"]["mean_C"] for e in self.evals.values()]
        return min(costs) if costs else math.inf


class RacingRun(OptimisationRun):
    """The paper's optimiser: random initial set, then cycles of 8 races and an evaluation.

    lookahead: race iterations asked per block (see ``Race``); changes batch sizes and wasted
    trials, never the outcome. ``trials_used`` counts the trials the races consumed.
    """

    method = "race"

    def __init__(self, exp: Experiment, condition: Condition, run: int, lookahead: int = 1) -> None:
        super().__init__(exp, condition, run)
        from flocking_core.ld.params import LDParams

        self.lookahead = int(lookahead)
        self.initial_index = initial_indices(exp.seed, run, self.grids)
        self.indices: Dict[str, int] = dict(self.initial_index)
        self.params = LDParams.from_mapping({k: self.grids[k][i] for k, i in self.indices.items()})
        self.cycle = 0  # cycles finished
        self.races: List[dict] = []  # one record per finished race
        self.cycle_records: List[dict] = []  # chosen set per finished cycle (0 = initial)
        self.current_race: Optional[Tuple[int, str]] = None

    def _mainline(self) -> Generator[Block, Dict[TrialKey, ResultRow], None]:
        self.cycle_records.append(
            {"cycle": 0, "indices": dict(self.indices), "params": self.params.as_dict(), "race_trials": 0,
             "cum_race_trials": 0}
        )
        self._open_eval(0, self.params, {"cum_race_trials": 0})
        for cycle in range(1, self.exp.cycles + 1):
            cycle_trials = 0
            for name in self.param_names:
                self.current_race = (cycle, name)
                grid = self.grids[name]
                race = Race(grid, self.exp.eta, self.exp.gamma, self.exp.epsilon, self.exp.max_iterations,
                            self.lookahead, self.exp.quantile, self.exp.eta_rule)
                used_before, done_flags = self.trials_used, {}
                point_params = {i: self.params.replace(**{name: v}) for i, v in enumerate(grid)}
                while not race.done:
                    block: Block = {}
                    where: Dict[TrialKey, Tuple[int, int]] = {}
                    for (i, j) in race.ask():
                        req = self._request(cycle, name, i, j, point_params[i], grid[i])
                        block[req.key] = req
                        where[req.key] = (i, j)
                    results = yield block
                    done_flags.update({where[k]: bool(results[k][4]) for k in block})
                    race.tell({where[k]: -results[k][3] for k in block})
                    self.trials_used = used_before + race.trials
                out = race.outcome
                assert out is not None
                cycle_trials += out.trials
                self.indices[name] = out.chosen_index
                self.params = self.params.replace(**{name: grid[out.chosen_index]})
                consumed = [done_flags[(i, j + 1)] for i, ys in race.samples.items() for j in range(len(ys))]
                self.races.append({"cycle": cycle, "param": name, **out.as_dict(),  # completed: of consumed trials
                                   "completed": sum(consumed) / max(1, len(consumed))})
            cycle_trials += yield from self._after_cycle(cycle)
            self.cycle = cycle
            self.current_race = None
            cum = self.cycle_records[-1]["cum_race_trials"] + cycle_trials
            self.cycle_records.append(
                {"cycle": cycle, "indices": dict(self.indices), "params": self.params.as_dict(),
                 "race_trials": cycle_trials, "cum_race_trials": cum}
            )
            self._open_eval(cycle, self.params, {"cum_race_trials": cum})

    def _after_cycle(self, cycle: int) -> Generator[Block, Dict[TrialKey, ResultRow], int]:
        """Yield extra blocks between a cycle's races and its evaluation; return their trials (none here)."""
        return 0
        yield  # a generator  # pragma: no cover

    def summary(self) -> dict:
        """Return the initial set, per cycle the chosen set, evaluation and races; totals and cap hits."""
        cycles = []
        for rec in self.cycle_records:
            ev = self.evals.get(rec["cycle"])
            cycles.append({**rec, "eval": None if ev is None else ev["stats"]})
        return {
            **self._summary_head(),
            "cycles_done": self.cycle,
            "trials_used": self.trials_used,
            "trials_evaluated": self.trials_told,
            "eval_trials_used": self.eval_trials_used,
            "cap_hits": sum(1 for r in self.races if r["cap_hit"]),
            "initial_indices": dict(self.initial_index),
            "cycles": cycles,
            "races": list(self.races),
        }

    def progress_fraction(self) -> float:
        """Share of the run's races and evaluations finished, in [0, 1]."""
        total = self.exp.cycles * len(self.param_names) + self.exp.cycles + 1
        done = len(self.races) + len(self.evals)
        return done / total
