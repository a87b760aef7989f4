"""Share the paper method's stored trials with a variant experiment on the same seeds (issue 14).

A trial's result depends only on its key and the experiment seed (``flocking_core.optimize.keys``),
so a variant experiment whose runs ask the same keys as the paper's method (the trap-escape race
does until its first escape) can replay them from the paper method's store instead of simulating
them again: ``seed_store`` copies those trials into the variant's store under the variant's name,
and ``flock optimize`` then replays them exactly as it does when it resumes.

    flock study findings-replay SRC.sqlite SRC_NAME EXPERIMENT.yaml DST.sqlite COND ...
"""
from __future__ import annotations

import argparse
import sqlite3
import sys
from typing import Sequence

from flocking_core.optimize.experiment_file import load_experiment
from flocking_core.optimize.store import ResultStore

__all__ = ["seed_store"]


def seed_store(src_db: str, src_name: str, experiment: str, dst_db: str, conditions: Sequence[str]) -> int:
    """Copy ``src_name``'s trials of ``conditions`` into ``dst_db`` under ``experiment``'s name; return how many."""
    exp = load_experiment(experiment)
    with ResultStore(dst_db) as store:
        store.register_experiment(exp.name, exp.config_hash(), exp.yaml_text, exp.resolved())
    conn = sqlite3.connect(dst_db, uri=True)
    try:
        cols = ", ".join(row[1] for row in conn.execute("PRAGMA table_info(trials)") if row[1] != "experiment")
        conn.execute("ATTACH DATABASE ? AS src", (f"file:{src_db}?mode=ro",))
        marks = ",".join("?" * len(conditions))
        cur = conn.execute(
            f"INSERT OR IGNORE INTO trials (experiment, {cols}) SELECT ?, {cols} FROM src.trials "
            f"WHERE experiment = ? AND method = 'race' AND condition IN ({marks})",
            [exp.name, src_name, *conditions])
        conn.commit()
        return int(cur.rowcount)
    finally:
        conn.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the copy from the command line."""
    p = argparse.ArgumentParser(prog="flock study findings-replay", description=__doc__.splitlines()[0])
    p.add_argument("src_db")
    p.add_argument("src_name")
    p.add_argument("experiment")
    p.add_argument("dst_db")
    p.add_argument("conditions", nargs="+")
    a = p.parse_args(argv)
    print(f"copied {seed_store(a.src_db, a.src_name, a.experiment, a.dst_db, a.conditions)} trials")
    return 0


if __name__ == "__main__":
    sys.exit(main())
