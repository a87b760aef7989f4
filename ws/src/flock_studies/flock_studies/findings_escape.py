"""The trap-escape race against the paper's method on the same seeds (issue 14).

Per run: the final (last cycle) set's evaluated cost and completed fraction, the optimisation
trials used (races, plus the escapes' trials), and the escapes taken. A run is *trapped* when its
final set completes none of its evaluation trials (every one times out).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .findings_stats import mean_ci

__all__ = ["run_row", "compare_escape", "escape_lines"]


def run_row(run: dict[str, Any]) -> dict[str, Any]:
    """Return a run's final cost, completed fraction, trials used, escapes and whether it is trapped."""
    last = run["cycles"][-1]["eval"]
    return {"run": int(run["run"]), "cost": float(last["mean_C"]), "completed": float(last["completed"]),
            "trials": int(run["trials_used"]), "escapes": len(run.get("escapes", [])),
            "trapped": float(last["completed"]) == 0.0}


def compare_escape(paper: Sequence[dict[str, Any]], escape: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Compare the runs of both methods present for the same run numbers (paired)."""
    by_run = {int(r["run"]): r for r in escape}
    pairs = [(run_row(p), run_row(by_run[int(p["run"])])) for p in paper if int(p["run"]) in by_run]
    out: dict[str, Any] = {"runs": len(pairs), "rows": [{"paper": a, "escape": b} for a, b in pairs]}
    for name, idx in (("paper", 0), ("escape", 1)):
        rows = [pr[idx] for pr in pairs]
        cost = np.array([r["cost"] for r in rows])
        trials = np.array([r["trials"] for r in rows])
        out[name] = {"trapped": sum(r["trapped"] for r in rows), "cost_mean": float(cost.mean()),
                     "cost_median": float(np.median(cost)),
                     "cost_std": float(cost.std(ddof=1)) if cost.size > 1 else 0.0,
                     "cost_worst": float(cost.max()), "trials_mean": float(trials.mean()),
                     "trials_total": int(trials.sum()), "runs_escaping": sum(r["escapes"] > 0 for r in rows)}
    if len(pairs) > 1:
        d = np.array([b["cost"] - a["cost"] for a, b in pairs])
        out["paired_cost_diff"] = mean_ci(d)
        out["identical_runs"] = int(sum(a == {**b, "escapes": 0} for a, b in pairs))
    return out


def escape_lines(cmp: dict[str, Any], condition: str) -> list[str]:
    """Return Markdown lines: a summary table of both methods and the runs that escaped."""
    from flocking_core.optimize.analysis import fmt, table

    lines = [f"**{condition}**, {cmp['runs']} runs, paired seeds:", ""]
    rows = []
    for name in ("paper", "escape"):
        s = cmp[name]
        rows.append([name, f"{s['trapped']}/{cmp['runs']}", fmt(s["cost_mean"]), fmt(s["cost_median"]),
                     fmt(s["cost_std"], 3), fmt(s["cost_worst"]), fmt(s["trials_mean"], 5), s["runs_escaping"]])
    lines += table(["method", "runs trapped", "final cost mean", "median", "std", "worst", "trials used per run",
                    "runs that escaped"], rows)
    if "paired_cost_diff" in cmp:
        d, lo, hi = cmp["paired_cost_diff"]
        lines += [f"Paired final-cost difference (escape - paper): {fmt(d)} (95 % CI {fmt(lo)} .. {fmt(hi)}); "
                  f"runs identical to the paper's method (no escape): {cmp['identical_runs']}/{cmp['runs']}.", ""]
    moved = [r for r in cmp["rows"] if r["escape"]["escapes"] or r["paper"]["trapped"]]
    if moved:
        lines += table(["run", "paper cost", "paper completed", "paper trials", "escape cost", "escape completed",
                        "escape trials", "escapes"],
                       [[r["paper"]["run"], fmt(r["paper"]["cost"]), fmt(r["paper"]["completed"], 2),
                         r["paper"]["trials"], fmt(r["escape"]["cost"]), fmt(r["escape"]["completed"], 2),
                         r["escape"]["trials"], r["escape"]["escapes"]] for r in moved])
    return lines
