"""Re-simulate a seeded random sample of a store's trials with the current engine and compare them bit for bit.

A results store is resumed across sessions whose simulation code may differ (``flock optimize`` warns then). This
check draws ``--sample`` stored trials of an experiment (optionally of some conditions and runs from ``--min-run``),
runs them again on the batch engine from their stored parameters, seed, theta, controller and the experiment's
timeout, and counts those whose T, D and I come back identical. Exit status 1 when any differs.
"""
from __future__ import annotations

import argparse
import json
import random
import sqlite3
import sys
from typing import Any, Sequence

COLUMNS = "world, theta, seed, controller, V, N, C_param, M, K0, K1, K2, P, T, D, I"


def verify_store(db: str, experiment: str, sample: int, conditions: Sequence[str] = (), min_run: int = 0,
                 seed: int = 0) -> dict[str, Any]:
    """Return ``{"checked", "identical", "differing"}`` for a seeded sample of ``experiment``'s stored trials."""
    from flocking_core.ld.params import LDParams
    from flocking_core.optimize.backends import engine_evaluate
    from flocking_core.trial.spec import TrialSpec

    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        found = con.execute("SELECT resolved FROM experiments WHERE name = ?", (experiment,)).fetchone()
        if found is None:
            raise ValueError(f"{db} holds no experiment '{experiment}'")
        timeout = float(json.loads(found[0])["timeout"])
        where, args = "experiment = ? AND run >= ?", [experiment, min_run]
        if conditions:
            where += f" AND condition IN ({', '.join('?' for _ in conditions)})"
            args += list(conditions)
        keys = [k for (k,) in con.execute(f"SELECT key FROM trials WHERE {where} ORDER BY key", args)]
        chosen = random.Random(seed).sample(keys, min(sample, len(keys)))
        rows = [con.execute(f"SELECT key, {COLUMNS} FROM trials WHERE experiment = ? AND key = ?",
                            (experiment, k)).fetchone() for k in chosen]
    by_world: dict[str, list[tuple[Any, ...]]] = {}
    for row in rows:
        by_world.setdefault(row[1], []).append(row)
    differing: list[str] = []
    for world, group in by_world.items():
        specs = [TrialSpec(params=LDParams(V=r[5], N=r[6], C=r[7], M=r[8], K0=r[9], K1=r[10], K2=r[11], P=r[12]),
                           theta=r[2], seed=r[3], timeout=timeout, record=False, controller=r[4]) for r in group]
        for r, got in zip(group, engine_evaluate(world, specs)):
            if (got.T, got.D, got.I) != (r[13], r[14], r[15]):
                differing.append(r[0])
    return {"checked": len(rows), "identical": len(rows) - len(differing), "differing": sorted(differing)}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check from the command line; print the counts; exit 1 when a trial differs."""
    p = argparse.ArgumentParser(prog="flock study findings-verify", description=__doc__.splitlines()[0])
    p.add_argument("db")
    p.add_argument("experiment")
    p.add_argument("--sample", type=int, default=100, help="trials to re-simulate")
    p.add_argument("--conditions", nargs="+", default=[], help="only these conditions")
    p.add_argument("--min-run", type=int, default=0, help="only runs >= this")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample")
    a = p.parse_args(argv)
    if a.sample < 1:
        p.error("--sample must be at least 1")
    try:
        got = verify_store(a.db, a.experiment, a.sample, a.conditions, a.min_run, a.seed)
    except (ValueError, sqlite3.Error) as err:
        print(f"flock study findings-verify: error: {err}", file=sys.stderr)
        return 2
    print(f"{a.db} {a.experiment}: {got['identical']}/{got['checked']} re-simulated trials bit-identical (T, D, I)"
          + (f"; differing: {', '.join(got['differing'][:10])}" if got["differing"] else ""))
    return 0 if not got["differing"] else 1


if __name__ == "__main__":
    sys.exit(main())
