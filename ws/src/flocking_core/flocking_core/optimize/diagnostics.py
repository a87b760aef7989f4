"""Racing diagnostics: how races ended, and why the eta rule fires or not.

A race stops early only when every other active point is removed; with y = -C < 0 that needs
``P_max - mean_i > D - eta * |P_max|`` for all of them (see ``race``), which is certain once the
Tukey critical difference D falls below ``eta * |P_max|``. For each race that hit the iteration
cap this module recomputes D over its final active points from the stored trials and reports
``r = D / |P_max|``. Since D shrinks roughly as 1/sqrt(iterations), a capped race would need
about ``cap * (r / eta)**2`` iterations before the eta rule could end it.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any, Dict, List, Sequence, Tuple, Union

import numpy as np

from .store import ResultStore
from .tukey import critical_difference

__all__ = ["RaceEnding", "race_endings", "summarise_endings"]

RaceId = Tuple[str, int, int, str]  # (condition, run, cycle, raced parameter)


# One finished race: condition, cap_hit, iterations, final_active (count), eliminated (count)
# and, for capped races, d_over_pmax (D / |P_max| at the cap).
RaceEnding = Dict[str, Any]


def _race_samples(store: ResultStore, experiment: str) -> Dict[RaceId, Dict[int, List[Tuple[int, float]]]]:
    """Return (iteration, y = -C) per design point, for every race of the experiment."""
    out: Dict[RaceId, Dict[int, List[Tuple[int, float]]]] = defaultdict(lambda: defaultdict(list))
    for cond, run, cycle, param, point, it, cost in store.race_costs(experiment):
        out[(cond, int(run), int(cycle), param)][int(point)].append((int(it), -float(cost)))
    return out


def race_endings(db_path: Union[str, Path], experiment: str, gamma: float, quantile: str = "fast") -> List[RaceEnding]:
    """Return every finished race of the racing runs stored in ``db_path``."""
    with ResultStore(db_path, readonly=True) as store:
        runs = store.runs(experiment, "race")
        samples = _race_samples(store, experiment) if any(r["cap_hits"] for r in runs) else {}
    endings: List[RaceEnding] = []
    for r in runs:
        for race in r["races"]:
            end: RaceEnding = {
                "condition": r["condition"], "cap_hit": bool(race["cap_hit"]), "iterations": int(race["iterations"]),
                "final_active": len(race["final_active"]), "eliminated": len(race["eliminated_at"]),
            }
            if race["cap_hit"]:
                pts = samples.get((r["condition"], int(r["run"]), int(race["cycle"]), race["param"]), {})
                rows = [[y for it, y in sorted(pts.get(i, [])) if it <= race["iterations"]]
                        for i in race["final_active"]]
                if len(rows) >= 2 and all(len(x) == race["iterations"] for x in rows):
                    mat = np.array(rows)
                    p_max = float(mat.mean(axis=1).max())
                    d = critical_difference(mat, gamma, quantile)
                    end["d_over_pmax"] = d / abs(p_max) if p_max != 0 else float("inf")
            endings.append(end)
    return endings


def summarise_endings(endings: Sequence[RaceEnding], eta: float, cap: int) -> Dict[str, dict]:
    """Summarise the race endings per condition.

    Per condition: races, share capped, mean final active points, median and quartiles of
    D/|P_max| at the cap, and the iterations the median capped race would need for the eta rule.
    """
    by_cond: Dict[str, List[RaceEnding]] = defaultdict(list)
    for e in endings:
        by_cond[e["condition"]].append(e)
    out: Dict[str, dict] = {}
    for cond, es in by_cond.items():
        ratios = np.array([e["d_over_pmax"] for e in es if "d_over_pmax" in e], dtype=float)
        capped = [e for e in es if e["cap_hit"]]
        q1, med, q3 = (np.percentile(ratios, [25, 50, 75]) if ratios.size else (np.nan,) * 3)
        out[cond] = {
            "races": len(es),
            "capped": len(capped),
            "early": [e["iterations"] for e in es if not e["cap_hit"]],
            "mean_final_active_capped": float(np.mean([e["final_active"] for e in capped])) if capped else float("nan"),
            "mean_eliminated": float(np.mean([e["eliminated"] for e in es])) if es else float("nan"),
            "ratio_q1": float(q1), "ratio_median": float(med), "ratio_q3": float(q3),
            "iterations_needed_median": float(cap * (med / eta) ** 2) if ratios.size else float("nan"),
        }
    return out
