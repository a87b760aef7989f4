"""The eta-rule readings at the race level: one race of one parameter at optimised sets (issue 14).

For each final set of a condition of the paper experiment, one parameter (P by default) is raced
from that set under each reading of eq. 9 (``race.ETA_RULES``: literal = the paper's method, tukey,
intent) and each failure rate, with the paper's eta, gamma, epsilon and iteration cap. Trial seeds
depend on (set, failure rate, point, iteration) only, so the readings race on common random numbers.
Re-running whole optimisations under each reading did not fit the study's compute; this isolates
what the reading changes: the chosen point, the trials a race takes, how often it hits the cap.

    flock study findings-races --db PAPER.sqlite --out RACES.json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from flocking_core.optimize.keys import derive_seed
from flocking_core.optimize.race import ETA_RULES, Race
from flocking_core.trial.task import F_DEFAULT_THETA

from .findings_profiles import final_sets

__all__ = ["race_sets", "main"]


def race_sets(sets: Sequence[dict[str, float]], param: str, grid: Sequence[float], world: str,
              thetas: Sequence[float], seed: int, cap: int = 30) -> list[dict[str, Any]]:
    """Race ``param`` at every set, under every eta rule and theta, all races in lockstep; one row per race."""
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    engine = BatchEngine(world)
    races = {(rule, theta, s): Race(grid, 0.05, 0.05, 10, cap, eta_rule=rule)
             for rule in ETA_RULES for theta in thetas for s in range(len(sets))}
    while not all(r.done for r in races.values()):
        asks = [(k, pi) for k, r in races.items() for pi in r.ask()]
        specs = [TrialSpec(params=LDParams.from_mapping({**sets[k[2]], param: grid[pi[0]]}), theta=k[1],
                           seed=derive_seed(seed, k[2], k[1], pi[0], pi[1]), timeout=600.0) for k, pi in asks]
        results = engine.run(specs)
        told: dict[Any, dict] = {}
        for (k, pi), res in zip(asks, results):
            told.setdefault(k, {})[pi] = -res.C
        for k, got in told.items():
            races[k].tell(got)
    rows = []
    for (rule, theta, s), r in races.items():
        out = r.outcome
        assert out is not None
        rows.append({"rule": rule, "theta": theta, "set": s, "chosen": out.chosen_value, "trials": out.trials,
                     "iterations": out.iterations, "cap_hit": out.cap_hit})
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Race the parameter at the final sets of ``--condition`` and write the rows to ``--out``."""
    from flocking_core.ld.params import DEFAULT_GRIDS

    p = argparse.ArgumentParser(prog="flock study findings-races", description=__doc__.splitlines()[0])
    p.add_argument("--db", required=True)
    p.add_argument("--experiment", default="findings30")
    p.add_argument("--condition", default="Obs2NF")
    p.add_argument("--param", default="P")
    p.add_argument("--world", default="obs2")
    p.add_argument("--seed", type=int, default=1414)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    sets = final_sets(a.db, a.experiment, a.condition)
    rows = race_sets(sets, a.param, DEFAULT_GRIDS[a.param], a.world, [0.0, F_DEFAULT_THETA], a.seed)
    Path(a.out).write_text(json.dumps(rows) + "\n")
    print(f"{len(rows)} races, {sum(r['trials'] for r in rows)} trials")
    return 0


if __name__ == "__main__":
    sys.exit(main())
