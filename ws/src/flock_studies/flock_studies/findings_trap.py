"""Why the paper's race traps (issue 25): the cost landscape at a trapped set and the race that led there.

``trap_landscape`` (simulation) scores a set and each of its one-parameter grid neighbours on common seeds under the
paper's cost and under ``task.timeout_cost: distance_to_goal``; ``first_race`` reads from a results store how the
points of one race of one run fared (the race that walked into the trap); ``trap_lines`` writes both as Markdown.

    flock study findings-trap OUT.json [--trials-at-set 200] [--trials 30]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["TRAP_SET", "trap_landscape", "first_race", "trap_lines", "main"]

# Obs2F run 0's final set in the paper experiment (docs/FINDINGS.md): the trap.
TRAP_SET = {"V": 0.05, "N": 1.0, "C": 1.1, "M": 0.5, "K0": 0.2, "K1": 4.0, "K2": 1.5, "P": 1.5}


def _score(engine: Any, params: Any, seeds: Sequence[int], theta: float, timeout: float) -> dict[str, Any]:
    """Mean T, D, I, C, completed share, remaining share R/R0 and the new cost of ``params`` over ``seeds``."""
    from flocking_core.optimize.keys import charged_row, engine_row
    from flocking_core.trial.spec import TrialSpec

    res = engine.run([TrialSpec(params=params, theta=theta, seed=s, timeout=timeout) for s in seeds])
    new = [charged_row(engine_row(r), "distance_to_goal", timeout)[3] for r in res]
    return {"trials": len(res), "C": float(np.mean([r.C for r in res])), "C_new": float(np.mean(new)),
            "C_each": [float(r.C) for r in res], "C_new_each": [float(c) for c in new],
            "completed": float(np.mean([r.completed for r in res])), "D": float(np.mean([r.D for r in res])),
            "T": float(np.mean([r.T for r in res])), "I": float(np.mean([r.I for r in res])),
            "remaining_share": float(np.mean([r.remaining / r.start_remaining for r in res]))}


def trap_landscape(at_set: int = 200, per_neighbour: int = 30, world: str = "obs2", theta: float | None = None,
                   timeout: float = 600.0, base_seed: int = 1000) -> dict[str, Any]:
    """Score ``TRAP_SET`` (``at_set`` seeds) and its one-parameter grid neighbours (the first ``per_neighbour``)."""
    from flocking_core.ld.params import DEFAULT_GRIDS, PARAM_NAMES, LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.task import F_DEFAULT_THETA

    theta = F_DEFAULT_THETA if theta is None else theta
    seeds = [base_seed + s for s in range(at_set)]
    trap = LDParams.from_mapping(TRAP_SET)
    engine = BatchEngine(world)
    rows = [{"param": "set", "value": None, **_score(engine, trap, seeds, theta, timeout)},
            {"param": "set", "value": "neighbour seeds", **_score(engine, trap, seeds[:per_neighbour], theta, timeout)}]
    for p in PARAM_NAMES:
        for v in DEFAULT_GRIDS[p]:
            if v != TRAP_SET[p]:
                rows.append({"param": p, "value": v, **_score(engine, dataclasses.replace(trap, **{p: v}),
                                                              seeds[:per_neighbour], theta, timeout)})
    return {"world": world, "theta": theta, "rows": rows}


def first_race(db: str, experiment: str, condition: str, run: int, cycle: int = 1) -> dict[str, Any]:
    """Return the first race of ``cycle`` in one run and how its design points fared.

    Per point: its consumed trials, the mean C (the race keeps -C), the completed share and the mean path D (m);
    and the point chosen.
    """
    from flocking_core.optimize.store import ResultStore

    with ResultStore(db, readonly=True) as store:
        summary = next(r for r in store.runs(experiment, method="race")
                       if r["condition"] == condition and r["run"] == run)
        race = next(r for r in summary["races"] if r["cycle"] == cycle)
        trials = store.trials(experiment, condition=condition, run=run, method="race", cycle=cycle,
                              phase=race["param"])
    last = {int(k): int(v) for k, v in race["eliminated_at"].items()}
    points: dict[int, list[dict[str, Any]]] = {}
    for t in trials:
        if t["iteration"] <= last.get(int(t["point"]), race["iterations"]):
            points.setdefault(int(t["point"]), []).append(t)
    out = [{"point": k, "value": float(ts[0]["value"]), "trials": len(ts), "C": -float(race["means"][str(k)]),
            "completed": float(np.mean([t["completed"] for t in ts])), "D": float(np.mean([t["D"] for t in ts]))}
           for k, ts in sorted(points.items())]
    return {"param": race["param"], "cycle": cycle, "run": run, "chosen": race["chosen_value"],
            "iterations": race["iterations"], "cap_hit": race["cap_hit"], "points": out}


def trap_lines(land: dict[str, Any], race: dict[str, Any] | None = None) -> list[str]:
    """Return Markdown: the set against its neighbours under both costs, and the race that chose the trap."""
    from flocking_core.optimize.analysis import fmt, table

    from .findings_stats import mean_ci

    at, same, nb = land["rows"][0], land["rows"][1], land["rows"][2:]
    paired = [mean_ci(np.array(r["C_each"]) - np.array(same["C_each"])) for r in nb]
    higher = sum(lo > 0 for _, lo, _ in paired)
    lower = [(r, d) for r, d in zip(nb, paired) if d[2] < 0]
    lower_new = [r for r in nb if mean_ci(np.array(r["C_new_each"]) - np.array(same["C_new_each"]))[2] < 0]
    cheaper = ", ".join(f"{r['param']} {r['value']:g} ({fmt(d[0], 2)} [{fmt(d[1], 2)}, {fmt(d[2], 2)}], D "
                        f"{fmt(r['D'], 2)} m)" for r, d in lower) or "none"
    lines = [f"At the trapped set ({', '.join(f'{k} {v:g}' for k, v in TRAP_SET.items())}; {land['world']}, theta "
             f"{land['theta']:g}, {at['trials']} trials): completed {fmt(at['completed'], 3)}, the robots' mean path "
             f"D = {fmt(at['D'], 3)} m in {fmt(at['T'], 3)} s, spread I = {fmt(at['I'], 3)} m, cost C = "
             f"{fmt(at['C'], 4)} = 20 + 0.2 D + I; they end {fmt(100 * at['remaining_share'], 3)} % of their start "
             "distance from B.",
             f"Its {len(nb)} one-parameter grid neighbours ({nb[0]['trials']} trials each on the set's first seeds, "
             f"paired; the set there: C = {fmt(same['C'], 4)}): completed at most "
             f"{fmt(max(r['completed'] for r in nb), 2)}. The paper's cost is higher (paired 95 % CI above 0) at "
             f"{higher} of {len(nb)}, lower at {len(lower)}: {cheaper}. Under distance_to_goal the set costs "
             f"{fmt(same['C_new'], 4)} and {len(lower_new)} of the {len(nb)} neighbours cost less (paired CI below 0).",
             ""]
    rows = []
    for p in dict.fromkeys(r["param"] for r in nb):
        mine = [r for r in nb if r["param"] == p]
        best = min(mine, key=lambda r: r["C"])
        best_new = min(mine, key=lambda r: r["C_new"])
        rows.append([p, f"{TRAP_SET[p]:g}", f"{best['value']:g}: {fmt(best['C'] - same['C'], 3)}",
                     fmt(max(r["completed"] for r in mine), 2), f"{fmt(min(r['D'] for r in mine), 3)}-"
                     f"{fmt(max(r['D'] for r in mine), 3)}",
                     f"{best_new['value']:g}: {fmt(best_new['C_new'] - same['C_new'], 3)}"])
    lines += table(["parameter", "trap value", "cheapest neighbour: C - C(set), paper cost", "completed (max)",
                    "D of the neighbours (m)", "cheapest neighbour: C - C(set), distance_to_goal"], rows)
    if race is not None:
        lines += [f"The first race of run {race['run']} (cycle {race['cycle']}, {race['param']}; "
                  f"{race['iterations']} iterations, chose {race['chosen']:g}), per design point (consumed trials):",
                  ""]
        lines += table([race["param"], "trials", "mean C", "completed", "mean D (m)"],
                       [[f"{p['value']:g}", p["trials"], fmt(p["C"], 4), fmt(p["completed"], 2), fmt(p["D"], 3)]
                        for p in race["points"]])
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Simulate the landscape and write it to OUT.json."""
    p = argparse.ArgumentParser(prog="flock study findings-trap", description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--trials-at-set", type=int, default=200)
    p.add_argument("--trials", type=int, default=30)
    a = p.parse_args(argv)
    t0 = time.time()
    land = trap_landscape(a.trials_at_set, a.trials)
    Path(a.out).write_text(json.dumps(land, indent=1) + "\n")
    print(f"wrote {a.out} ({len(land['rows']) - 2} neighbours) in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
