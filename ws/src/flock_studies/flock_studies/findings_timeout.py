"""The paper's cost against ``task.timeout_cost: distance_to_goal`` on the same seeds (issue 25 item 2).

Per run: the final set's cost by the paper's eq. 1 (recomputed from the stored T, D, I of its evaluation trials,
so the two costs are compared on one scale), its completed share, the optimisation trials the run used, and
whether it is trapped (its final set completes no evaluation trial). The paper method's and the escape race's
runs come from their stores or, where a store is not at hand, from the per-run rows an earlier
``flock study findings`` wrote (``findings.json``, ``escape_<condition>.rows``).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .findings_escape import run_row
from .findings_stats import mean_ci

__all__ = ["paper_cost_rows", "cycle_costs", "convergence", "rows_from_json", "compare_costs", "timeout_lines"]


def paper_cost_rows(db: str, experiment: str, condition: str) -> dict[int, dict[str, Any]]:
    """Return per finished run its final set's paper cost (eq. 1 from T, D, I), completed share, trials, trapped."""
    from flocking_core.optimize.store import ResultStore
    from flocking_core.trial.task import CostWeights

    w = CostWeights()
    out: dict[int, dict[str, Any]] = {}
    with ResultStore(db, readonly=True) as store:
        runs = [r for r in store.runs(experiment, method="race") if r["condition"] == condition and r["done"]]
        for r in runs:
            last = r["cycles"][-1]["cycle"]
            ev = store.trials(experiment, condition=condition, run=r["run"], method="race", cycle=last, phase="eval")
            paper = [w.alpha * t["T"] + w.beta * t["D"] + w.gamma * t["I"] for t in ev]
            row = run_row(r)
            out[int(r["run"])] = {**row, "cost": float(np.mean(paper)), "cost_own": row["cost"],
                                  "params": r["cycles"][-1]["params"]}
    return out


def cycle_costs(db: str, experiment: str, condition: str) -> np.ndarray:
    """Return the finished runs' paper cost (eq. 1 over each cycle's evaluation trials): runs x cycles 0..last."""
    from flocking_core.optimize.store import ResultStore
    from flocking_core.trial.task import CostWeights

    w = CostWeights()
    with ResultStore(db, readonly=True) as store:
        done = sorted(int(r["run"]) for r in store.runs(experiment, method="race")
                      if r["condition"] == condition and r["done"])
        ev = [t for t in store.trials(experiment, condition=condition, method="race", phase="eval") if t["run"] in done]
    cycles = 1 + max(t["cycle"] for t in ev)
    total, count = np.zeros((len(done), cycles)), np.zeros((len(done), cycles))
    index = {r: i for i, r in enumerate(done)}
    for t in ev:
        total[index[t["run"]], t["cycle"]] += w.alpha * t["T"] + w.beta * t["D"] + w.gamma * t["I"]
        count[index[t["run"]], t["cycle"]] += 1
    return total / np.maximum(count, 1)


def convergence(costs: np.ndarray) -> dict[str, Any]:
    """Return the first settled cycle by the repeated-measures ANOVA (Greenhouse-Geisser) and by the one-way one."""
    from flocking_core.optimize.analysis import ANOVA_P, oneway_p

    from .findings_stats import first_settled_rm

    last = costs.shape[1] - 1
    oneway = next((c for c in range(1, last) if oneway_p([costs[:, k] for k in range(c, last + 1)]) >= ANOVA_P),
                  last)
    return {"runs": int(costs.shape[0]), "first_settled_rm": first_settled_rm(costs, ANOVA_P),
            "first_settled_oneway": oneway, "mean_cost_per_cycle": [float(x) for x in costs.mean(axis=0)]}


def rows_from_json(path: str, condition: str) -> dict[str, dict[int, dict[str, Any]]]:
    """Return the paper and escape per-run rows of ``condition`` from an earlier findings.json."""
    data = json.loads(Path(path).read_text())[f"escape_{condition}"]["rows"]
    return {m: {int(r[m]["run"]): r[m] for r in data} for m in ("paper", "escape")}


def _summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    cost = np.array([r["cost"] for r in rows])
    trials = np.array([r["trials"] for r in rows])
    return {"runs": len(rows), "trapped": [int(r["run"]) for r in rows if r["trapped"]],
            "cost_mean": float(cost.mean()), "cost_median": float(np.median(cost)),
            "cost_std": float(cost.std(ddof=1)) if cost.size > 1 else 0.0, "cost_worst": float(cost.max()),
            "completed_mean": float(np.mean([r["completed"] for r in rows])), "trials_mean": float(trials.mean())}


def compare_costs(methods: dict[str, dict[int, dict[str, Any]]], new: str = "distance_to_goal") -> dict[str, Any]:
    """Compare the methods on the runs all of them have: summaries, and the paired differences against ``new``."""
    from scipy.stats import wilcoxon

    runs = sorted(set.intersection(*(set(m) for m in methods.values())))
    out: dict[str, Any] = {"runs": runs, "summary": {k: _summary([m[r] for r in runs]) for k, m in methods.items()},
                           "rows": {k: [m[r] for r in runs] for k, m in methods.items()}, "paired": {}}
    for k, m in methods.items():
        if k == new or len(runs) < 2:
            continue
        d = np.array([methods[new][r]["cost"] - m[r]["cost"] for r in runs])
        dt = np.array([methods[new][r]["trials"] - m[r]["trials"] for r in runs], dtype=float)
        untrapped = [r for r in runs if not m[r]["trapped"] and not methods[new][r]["trapped"]]
        du = np.array([methods[new][r]["cost"] - m[r]["cost"] for r in untrapped])
        out["paired"][k] = {"cost_diff": mean_ci(d), "wilcoxon_p": float(wilcoxon(d).pvalue) if np.any(d) else 1.0,
                            "trials_diff": mean_ci(dt), "untrapped_runs": len(untrapped),
                            "cost_diff_untrapped": mean_ci(du) if du.size > 1 else None,
                            "wilcoxon_p_untrapped": float(wilcoxon(du).pvalue) if du.size > 1 and np.any(du) else None}
    return out


def timeout_lines(cmp: dict[str, Any], condition: str) -> list[str]:
    """Return Markdown: one row per method, the paired differences, and the runs any method left trapped."""
    from flocking_core.optimize.analysis import fmt, table

    runs = cmp["runs"]
    lines = [f"**{condition}**, runs {', '.join(map(str, runs))} ({len(runs)} runs, paired seeds); final cost = the "
             "paper's eq. 1 over the final set's 30 evaluation trials, for every method:", ""]
    rows = [[k, f"{len(s['trapped'])}/{s['runs']}" + (f" ({', '.join(map(str, s['trapped']))})"
                                                      if s["trapped"] else ""),
             fmt(s["cost_mean"]), fmt(s["cost_median"]), fmt(s["cost_std"], 3), fmt(s["cost_worst"]),
             fmt(s["completed_mean"], 3), fmt(s["trials_mean"], 5)] for k, s in cmp["summary"].items()]
    lines += table(["method", "runs trapped", "final cost mean", "median", "std", "worst", "completed (final set)",
                    "optimisation trials per run"], rows)
    for k, p in cmp["paired"].items():
        d, lo, hi = p["cost_diff"]
        t, tlo, thi = p["trials_diff"]
        text = (f"distance_to_goal - {k}: final cost {fmt(d, 3)} [{fmt(lo, 3)}, {fmt(hi, 3)}] (Wilcoxon p = "
                f"{p['wilcoxon_p']:.2g}); trials per run {fmt(t, 4)} [{fmt(tlo, 4)}, {fmt(thi, 4)}]")
        if p["cost_diff_untrapped"] is not None:
            u, ulo, uhi = p["cost_diff_untrapped"]
            same = max(abs(u), abs(ulo), abs(uhi)) < 1e-9
            text += (f"; over the {p['untrapped_runs']} runs neither left trapped: " +
                     ("the same final cost in every run" if same else f"{fmt(u, 3)} [{fmt(ulo, 3)}, {fmt(uhi, 3)}] "
                      f"(Wilcoxon p = {p['wilcoxon_p_untrapped']:.2g})"))
        lines += [text + ".", ""]
    names = list(cmp["rows"])
    moved = [i for i, r in enumerate(runs) if any(cmp["rows"][k][i]["trapped"] for k in names)]
    if moved:
        head = ["run"] + [f"{k}: cost / completed / trials" for k in names]
        cell = "{} / {} / {}"
        lines += table(head, [[runs[i]] + [cell.format(fmt(cmp["rows"][k][i]["cost"]),
                                                       fmt(cmp["rows"][k][i]["completed"], 2),
                                                       cmp["rows"][k][i]["trials"]) for k in names] for i in moved])
    return lines
