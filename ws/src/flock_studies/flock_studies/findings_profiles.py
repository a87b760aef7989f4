"""Why a finding does (not) appear: cost profiles along one parameter at optimised sets (issue 14).

A finding about frequency curves says where the optimiser ends; a profile says where the cost is
lowest. For each of the 10 final sets of one condition of the paper experiment, one parameter is
swept over its grid (the others fixed) with ``trials`` trials a point, under each modelling variant
(world, failure rate theta, robot model / avoidance law); common seeds across variants pair them.
The cost weights vary after the fact: rows keep T, D and I. Rows go to a JSON-lines file (resumable:
labels already there are skipped).

    flock study findings-profiles --db PAPER.sqlite --experiment findings30 --out ROWS.jsonl
    flock study findings-profiles --db X.sqlite --experiment X --sets-condition Obs2F --seed 25 --out ROWS.jsonl
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from flocking_core.optimize.keys import derive_seed
from flocking_core.trial.task import F_DEFAULT_THETA

from .findings import load_runs

__all__ = ["VARIANTS", "WEIGHTS", "final_sets", "profile_rows", "optimum", "main"]

HERE = Path(__file__).resolve().parent / "findings_exp"
# label -> (parameter swept, condition whose final sets are used, world, robot, theta)
VARIANTS: dict[str, tuple[str, str, str, str, float]] = {
    "P obs2 NF": ("P", "Obs2NF", "obs2", "moorebot", 0.0),
    "P obs2 F": ("P", "Obs2NF", "obs2", "moorebot", F_DEFAULT_THETA),
    "P obs2 F x4": ("P", "Obs2NF", "obs2", "moorebot", 4 * F_DEFAULT_THETA),
    "P deep NF": ("P", "Obs2NF", str(HERE / "obs2_deep.yaml"), "moorebot", 0.0),
    "P deep F": ("P", "Obs2NF", str(HERE / "obs2_deep.yaml"), "moorebot", F_DEFAULT_THETA),
    "P near NF": ("P", "Obs2NF", str(HERE / "obs2_near.yaml"), "moorebot", 0.0),
    "P near F": ("P", "Obs2NF", str(HERE / "obs2_near.yaml"), "moorebot", F_DEFAULT_THETA),
    "P dither NF": ("P", "Obs2NF", "obs2", str(HERE / "moorebot_dither.yaml"), 0.0),
    "P dither F": ("P", "Obs2NF", "obs2", str(HERE / "moorebot_dither.yaml"), F_DEFAULT_THETA),
    "N obs1 NF": ("N", "Obs1NF", "obs1", "moorebot", 0.0),
    "N obs2 NF": ("N", "Obs1NF", "obs2", "moorebot", 0.0),
    "N obs1 F": ("N", "Obs1NF", "obs1", "moorebot", F_DEFAULT_THETA),
    "N obs2 F": ("N", "Obs1NF", "obs2", "moorebot", F_DEFAULT_THETA),
}
# cost weights (alpha, beta, gamma) applied after the fact; "default" = flocking_core.trial.task.CostWeights
WEIGHTS: dict[str, tuple[float, float, float]] = {
    "default": (1.0 / 30.0, 0.2, 1.0),
    "time only": (1.0 / 30.0, 0.0, 0.0),
    "spread x3": (1.0 / 30.0, 0.2, 3.0),
    "path x3": (1.0 / 30.0, 0.6, 1.0),
}


def final_sets(db: str, experiment: str, condition: str, runs: int = 10) -> list[dict[str, float]]:
    """Return the final (last cycle) parameter sets of runs 0..runs-1 of ``condition``."""
    return [r["cycles"][-1]["params"] for r in load_runs(db, experiment, runs)[condition]]


def profile_rows(label: str, sets: Sequence[dict[str, float]], grid: Sequence[float], trials: int,
                 seed: int) -> list[dict[str, Any]]:
    """Simulate the profile ``label`` (``VARIANTS``) at every set; one row per trial."""
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    param, _, world, robot, theta = VARIANTS[label]
    specs, where = [], []
    for s, base in enumerate(sets):
        for k, value in enumerate(grid):
            params = LDParams.from_mapping({**base, param: value})
            for t in range(trials):
                specs.append(TrialSpec(params=params, theta=theta, seed=derive_seed(seed, s, k, t), timeout=600.0))
                where.append((s, k, t))
    results = BatchEngine(world, robot=robot).run(specs)
    return [{"label": label, "set": s, "point": k, "value": grid[k], "trial": t, "T": r.T, "D": r.D, "I": r.I,
             "C": r.C, "completed": bool(r.completed)} for (s, k, t), r in zip(where, results)]


def optimum(rows: Sequence[dict[str, Any]], n_sets: int, n_points: int,
            weights: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Return per set the design-point index of the lowest mean cost, and the (sets x points) mean costs."""
    a, b, g = weights
    total = np.zeros((n_sets, n_points))
    count = np.zeros((n_sets, n_points))
    for r in rows:
        total[r["set"], r["point"]] += a * r["T"] + b * r["D"] + g * r["I"]
        count[r["set"], r["point"]] += 1
    mean = total / np.maximum(count, 1)
    return np.argmin(mean, axis=1), mean


def main(argv: Sequence[str] | None = None) -> int:
    """Simulate every profile not yet in ``--out``."""
    from flocking_core.ld.params import DEFAULT_GRIDS

    p = argparse.ArgumentParser(prog="flock study findings-profiles", description=__doc__.splitlines()[0])
    p.add_argument("--db", required=True)
    p.add_argument("--experiment", default="findings30")
    p.add_argument("--out", required=True)
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--seed", type=int, default=14)
    p.add_argument("--labels", nargs="+", default=list(VARIANTS))
    p.add_argument("--sets-condition", help="take every label's sets from this condition (default: the label's own)")
    p.add_argument("--sets", type=int, default=10, help="the final sets of runs 0..SETS-1 (those finished)")
    a = p.parse_args(argv)
    out = Path(a.out)
    done = {json.loads(line)["label"] for line in out.read_text().splitlines()} if out.exists() else set()
    for label in a.labels:
        if label in done:
            continue
        t0 = time.time()
        param, cond = VARIANTS[label][:2]
        cond = a.sets_condition or cond
        rows = profile_rows(label, final_sets(a.db, a.experiment, cond, a.sets), DEFAULT_GRIDS[param], a.trials,
                            a.seed)
        with out.open("a") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in rows)
        print(f"{label}: {len(rows)} trials in {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
